#version 420 core
// The defect pass (PASS_DEFECTS): one 4 x 4 px point sprite per block of framebuffer pixels
// near a defect, centred on the block (framebuffer pixel coordinates, y = 0 at
// gl_FragCoord.y = 0). The engine puts the blocks on the framebuffer's 4 x 4 grid, so no pixel
// is covered twice (sim/camera/gl/split.py).
layout(location = 0) in vec2 a_px;
uniform ivec2 u_fb;  // framebuffer size [px]
void main()
{
    gl_Position = vec4(a_px / vec2(u_fb) * 2.0 - 1.0, 0.0, 1.0);
    gl_PointSize = 4.0;
}
