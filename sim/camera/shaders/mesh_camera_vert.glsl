#version 330 core
// The part's mesh seen by the camera (or, for the shadow pass, by the projector). Vertices are
// expanded per face so gl_PrimitiveID is the face index and each face carries its own normal.
layout(location = 0) in vec3 a_position;   // part frame [mm]
layout(location = 1) in vec3 a_normal;     // shading normal (face normal, or smooth)
layout(location = 2) in vec3 a_fnormal;    // geometric face normal

uniform mat4 u_clip;  // part frame -> clip space of the device drawing this pass

out vec3 v_pos;
out vec3 v_normal;
flat out vec3 v_fnormal;

void main()
{
    v_pos = a_position;
    v_normal = a_normal;
    v_fnormal = a_fnormal;
    gl_Position = u_clip * vec4(a_position, 1.0);
}
