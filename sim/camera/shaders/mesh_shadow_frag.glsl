#version 330 core
// The projector's shadow map: distance [mm] from the projector's centre to the nearest surface.
in vec3 v_pos;
in vec3 v_normal;
flat in vec3 v_fnormal;
uniform vec3 u_proj_pos;
layout(location = 0) out vec4 frag;
void main()
{
    frag = vec4(length(v_pos - u_proj_pos), 0.0, 0.0, 1.0);
}
