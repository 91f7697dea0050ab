#version 330
// Round points (handles, contour points) with a smooth edge, premultiplied.
in vec4 v_color;
out vec4 f_color;

void main() {
    float r = length(gl_PointCoord - vec2(0.5)) * 2.0;
    float a = v_color.a * clamp((1.0 - r) * 4.0, 0.0, 1.0);
    if (a <= 0.0) discard;
    f_color = vec4(v_color.rgb * a, a);
}
