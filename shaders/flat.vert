#version 330
// Untextured geometry (wireframe, outlines, handles, overlays) with a colour per vertex.
uniform mat3 u_view;
in vec2 in_pos;
in vec4 in_color;
out vec4 v_color;

void main() {
    vec3 ndc = u_view * vec3(in_pos, 1.0);
    gl_Position = vec4(ndc.xy, 0.0, 1.0);
    v_color = in_color;
}
