#version 330
// The checkerboard under transparent pixels: squares of 8 px on screen, light and mid
// grey, premultiplied; the per-vertex colour gives only the opacity (1: opaque).
in vec4 v_color;
out vec4 f_color;

void main() {
    float light = mod(floor(gl_FragCoord.x / 8.0) + floor(gl_FragCoord.y / 8.0), 2.0);
    f_color = vec4(vec3(mix(0.6, 0.8, light)) * v_color.a, v_color.a);
}
