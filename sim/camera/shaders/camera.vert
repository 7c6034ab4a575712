#version 420 core
// One triangle that covers the whole framebuffer (no vertex buffers: gl_VertexID 0, 1, 2).
// Every pixel of every tile is shaded by camera.frag, which casts its own rays.
void main()
{
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
