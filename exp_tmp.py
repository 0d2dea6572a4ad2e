import numpy as np, time
from slicer import Camera, render, image
from slicer.reference import reference_iso
from slicer.synthetic import ct_head
vol = ct_head()
for v in ("superior","anterior"):
    cam = Camera.fit(vol, view=v, width=100, height=100)
    gl = render(vol, cam, None, compositing="iso", iso=-300.0).image
    t=time.time(); ref, info = reference_iso(vol, cam, -300.0); 
    d=np.abs(gl-ref)
    print(v, time.time()-t, "mean", d.mean(), "p99", np.percentile(d,99), "max", d.max(), "coverage", (gl[...,3]>0).mean(), (ref[...,3]>0).mean())
    image.save_image(f"/tmp/ref_{v}.png", np.concatenate([gl, ref.astype(np.float32)], axis=1), force=True)
