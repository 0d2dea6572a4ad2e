#version 330 core
// Dear ImGui's draw lists (slicer/app/imgui_gl.py): 2D triangles in window pixels (y down),
// textured by the font atlas (or any ImGui texture), vertex colours in sRGB bytes, drawn
// straight into the sRGB-encoded window (as ImGui's own OpenGL3 backend does).
// One file, two stages: the loader inserts "#define VERTEX_SHADER" or "#define FRAGMENT_SHADER".

#if defined VERTEX_SHADER

uniform mat4 u_projection;
in vec2 in_pos;
in vec2 in_uv;
in vec4 in_color;
out vec2 v_uv;
out vec4 v_color;

void main() {
    v_uv = in_uv;
    v_color = in_color;
    gl_Position = u_projection * vec4(in_pos, 0.0, 1.0);
}

#elif defined FRAGMENT_SHADER

uniform sampler2D u_texture;
in vec2 v_uv;
in vec4 v_color;
out vec4 f_color;

void main() {
    f_color = v_color * texture(u_texture, v_uv);
}

#endif
