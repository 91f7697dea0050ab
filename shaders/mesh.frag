#version 330
// Samples the image and writes premultiplied alpha, so multisample
// resolves and blending at the object's outline stay fringe-free.
uniform sampler2D u_image;
uniform float u_opacity;
in vec2 v_uv;
out vec4 f_color;

void main() {
    vec4 c = texture(u_image, v_uv);
    float a = c.a * u_opacity;
    f_color = vec4(c.rgb * a, a);
}
