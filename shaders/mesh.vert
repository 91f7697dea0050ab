#version 330
// Textured mesh: positions in output pixels (x right, y down), texture
// coordinates from the rest positions divided by the image size.
uniform mat3 u_view;          // output pixels -> normalised device coordinates
in vec2 in_pos;
in vec2 in_uv;
out vec2 v_uv;

void main() {
    vec3 ndc = u_view * vec3(in_pos, 1.0);
    gl_Position = vec4(ndc.xy, 0.0, 1.0);
    v_uv = in_uv;
}
