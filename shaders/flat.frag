#version 330
// Premultiplied output of a per-vertex colour.
in vec4 v_color;
out vec4 f_color;

void main() {
    f_color = vec4(v_color.rgb * v_color.a, v_color.a);
}
