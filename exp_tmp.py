import numpy as np
from slicer import Camera, Classification, Sampling, Volume
from slicer.renderer import Renderer
from preint.transfer import TransferFunction
vol = Volume(np.full((64,64,64), 0.5, np.float32), spacing=(1/63,)*3)
tf = TransferFunction([0.0, 1.0], [[1,0.5,0.2],[1,0.5,0.2]], [2.0, 2.0])
cam = Camera.fit(vol.extent, width=32, height=32, azimuth=30, elevation=20)
with Renderer() as r:
    a = r.render(vol, cam, Classification(tf=tf), Sampling(slices=1, split="none")).image
    b = r.render(vol, cam, Classification(tf=tf), Sampling(slices=1, split="nodes")).image
print(np.abs(a-b).max(), a[16,16], b[16,16])
