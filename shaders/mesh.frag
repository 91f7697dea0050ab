#version 330
// Samples the image and writes premultiplied alpha, so multisample
// resolves and blending at the object's outline stay fringe-free.
// On screen the image may be a smaller copy (the proxy) with a sharper
// one of part of it (the level of detail) used where it covers.
uniform sampler2D u_image;
uniform sampler2D u_detail;
uniform vec4 u_detail_rect;  // the detail's part of the image: origin (xy), 1 / size (zw)
uniform bool u_use_detail;
uniform float u_opacity;
in vec2 v_uv;
out vec4 f_color;

void main() {
    vec4 c;
    if (u_use_detail) {  // a uniform branch; derivatives are taken before the inner one
        vec2 duv = (v_uv - u_detail_rect.xy) * u_detail_rect.zw;
        vec2 gx = dFdx(v_uv), gy = dFdy(v_uv);
        bool inside = all(greaterThanEqual(duv, vec2(0.0))) && all(lessThanEqual(duv, vec2(1.0)));
        c = inside ? textureGrad(u_detail, duv, gx * u_detail_rect.zw, gy * u_detail_rect.zw)
                   : textureGrad(u_image, v_uv, gx, gy);
    } else {
        c = texture(u_image, v_uv);
    }
    float a = c.a * u_opacity;
    f_color = vec4(c.rgb * a, a);
}
