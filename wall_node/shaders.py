"""GLSL sources of the wall renderer (OpenGL 3.3 core).

Everything is eye-relative: positions and lights are passed with the eye at the origin
(``T(-eye) @ model`` composed in float64, then cast), so large CAVE coordinates keep their
precision. Shading is Phong, per fragment (or per vertex for the ``PER_VERTEX`` variant), the
same formula as :mod:`cave.model.highlight`. The emphasis is a second pass over the emphasised faces
only (highlighted and neighbours, at equal depth: ``invariant gl_Position``), so its cost
scales with the highlight's area, not the screen's. With ``EMPHASIS`` defined the fragment
shader reads the face's class (1 highlighted, 2 neighbour) from an integer texture indexed by
``gl_PrimitiveID`` of that pass: neighbours are darkened by lowering HLS lightness (the same conversion as
:mod:`cave.model.color`, including the near-grey rule), and for the suppressed eye the specular term
is removed on highlighted and neighbour faces (and on any fragment that would still saturate)
and nothing is darkened. Colours are clamped to [0, 1] before
the darkening, as in the paper.

**Variants** (``#define`` lines written in by :func:`source`, one program per distinct set,
chosen by :func:`defines`): ``N_LIGHTS n`` fixes the light count at compile time (a constant,
unrolled loop and arrays of ``n``; without it the arrays hold ``cave.config.MAX_LIGHTS`` lights
and the uniform ``n_lights`` bounds the loop, the generic form other passes share);
``SHININESS_ZERO`` / ``SHININESS_POSITIVE`` take the material's ``shininess == 0`` test out of
the fragment; ``EMPHASIS``, ``SUPPRESS`` (the suppressed eye) and ``PER_VERTEX`` as above.
The Phong loop has no branches: a light behind the face adds nothing through ``max(ndl, 0)``
and a select, which measured 0.66-0.94x the frame time of the loop with ``continue`` and the
``1e-12`` guards on llvmpipe, the same pixels within 1/255. ``COPY_*`` draws an eye's image
into a window viewport pixel for pixel (a triangle that covers the viewport).
"""

from cave.config import MAX_LIGHTS

VERTEX = """
#version 330
uniform mat4 mvp;            // projection @ view @ model
uniform mat4 model_rel;      // T(-eye) @ model
uniform mat3 normal_matrix;  // inverse transpose of model's 3x3
in vec3 in_pos;
in vec3 in_normal;
out vec3 v_pos;              // eye-relative position
out vec3 v_normal;
invariant gl_Position;       // both passes put the same faces at the same depth
#ifdef PER_VERTEX
out vec3 v_diffuse;
out vec3 v_specular;
#endif
SHADING
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_pos = (model_rel * vec4(in_pos, 1.0)).xyz;
    v_normal = normal_matrix * in_normal;
#ifdef PER_VERTEX
    phong(v_pos, normalize(v_normal), v_diffuse, v_specular);
#endif
}
"""

SHADING = """
#ifdef N_LIGHTS
#define LIGHT_SLOTS N_LIGHTS
#define LIGHT_COUNT N_LIGHTS
#else
#define LIGHT_SLOTS MAX_LIGHTS
#define LIGHT_COUNT n_lights
uniform int n_lights;
#endif
#if LIGHT_SLOTS > 0
uniform vec3 light_pos[LIGHT_SLOTS];   // eye-relative
uniform vec3 light_int[LIGHT_SLOTS];
#endif
uniform vec3 kd;
uniform vec3 ks;
uniform vec3 ka;
uniform float shininess;
#ifdef SPECULAR_EYE
uniform vec3 spec_eye;                 // eye-relative: the point the specular term is seen from (highlight.mode)
#endif
void phong(vec3 p, vec3 n, out vec3 diffuse, out vec3 specular) {
    // max(): no division by zero for the eye or a light at the point (the 1e-12 m of cave.model.highlight)
#ifdef SPECULAR_EYE
    vec3 v = spec_eye - p;
    v *= inversesqrt(max(dot(v, v), 1e-24));
#else
    vec3 v = -p * inversesqrt(max(dot(p, p), 1e-24));
#endif
    diffuse = ka;
    specular = vec3(0.0);
#if LIGHT_SLOTS > 0
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l = light_pos[i] - p;
        l *= inversesqrt(max(dot(l, l), 1e-24));
        float ndl = dot(n, l);
        float rv = clamp(dot(2.0 * ndl * n - l, v), 0.0, 1.0);
#if defined(SHININESS_ZERO)
        float s = 1.0;                   // rv^0, as numpy's power(0, 0) = 1
#elif defined(SHININESS_POSITIVE)
        float s = pow(rv, shininess);    // pow(0, shininess > 0) = 0 is defined
#else
        float s = shininess == 0.0 ? 1.0 : pow(rv, shininess);
#endif
        diffuse += light_int[i] * kd * max(ndl, 0.0);
        specular += light_int[i] * ks * (ndl > 0.0 ? s : 0.0);
    }
#endif
}
"""

FRAGMENT = """
#version 330
in vec3 v_pos;
in vec3 v_normal;
#ifdef PER_VERTEX
in vec3 v_diffuse;
in vec3 v_specular;
#endif
out vec4 frag_color;
SHADING
#ifdef EMPHASIS
uniform usampler2D face_class;
uniform int class_width;
uniform float darkening;
const float GREY_EPS = 1e-6;

vec3 rgb_to_hls(vec3 c) {
    float maxc = max(c.r, max(c.g, c.b));
    float minc = min(c.r, min(c.g, c.b));
    float sumc = maxc + minc;
    float rangec = maxc - minc;
    float l = sumc * 0.5;
    if (rangec < GREY_EPS) return vec3(0.0, l, 0.0);
    float s = l <= 0.5 ? rangec / sumc : rangec / (2.0 - maxc - minc);
    float rc = (maxc - c.r) / rangec;
    float gc = (maxc - c.g) / rangec;
    float bc = (maxc - c.b) / rangec;
    float h;
    if (c.r == maxc) h = bc - gc;
    else if (c.g == maxc) h = 2.0 + rc - bc;
    else h = 4.0 + gc - rc;
    return vec3(fract(h / 6.0), l, s);
}

float hls_v(float m1, float m2, float hue) {
    hue = fract(hue);
    if (hue < 1.0 / 6.0) return m1 + (m2 - m1) * hue * 6.0;
    if (hue < 0.5) return m2;
    if (hue < 2.0 / 3.0) return m1 + (m2 - m1) * (2.0 / 3.0 - hue) * 6.0;
    return m1;
}

vec3 hls_to_rgb(vec3 hls) {
    float h = hls.x, l = hls.y, s = hls.z;
    if (s == 0.0) return vec3(l);
    float m2 = l <= 0.5 ? l * (1.0 + s) : l + s - l * s;
    float m1 = 2.0 * l - m2;
    return vec3(hls_v(m1, m2, h + 1.0 / 3.0), hls_v(m1, m2, h), hls_v(m1, m2, h - 1.0 / 3.0));
}
#endif

void main() {
    vec3 diffuse, specular;
#ifdef PER_VERTEX
    diffuse = v_diffuse;
    specular = v_specular;
#else
    phong(v_pos, normalize(v_normal), diffuse, specular);
#endif
#ifdef EMPHASIS
    uint cls = texelFetch(face_class, ivec2(gl_PrimitiveID % class_width, gl_PrimitiveID / class_width), 0).r;
#ifdef SUPPRESS
    // The suppressed eye sees the object without its highlight: the emphasised region (highlighted
    // faces and their neighbours) loses the specular term, and so does any fragment that would
    // still saturate (a rim face the classification's sample points missed). Nothing is darkened.
    if (cls != 0u || all(greaterThanEqual(diffuse + specular, vec3(1.0)))) specular = vec3(0.0);
    vec3 c = clamp(diffuse + specular, 0.0, 1.0);
#else
    vec3 c = clamp(diffuse + specular, 0.0, 1.0);
    if (cls == 2u) {
        vec3 hls = rgb_to_hls(c);
        hls.y *= 1.0 - darkening;
        c = clamp(hls_to_rgb(hls), 0.0, 1.0);
    }
#endif
#else
#ifdef SUPPRESS
    // the suppressed eye, outside the emphasised region: no fragment may saturate
    if (all(greaterThanEqual(diffuse + specular, vec3(1.0)))) specular = vec3(0.0);
#endif
    vec3 c = clamp(diffuse + specular, 0.0, 1.0);
#endif
    frag_color = vec4(c, 1.0);
}
"""

FLAT = """
#version 330
uniform mat4 mvp;
in vec3 in_pos;
invariant gl_Position;
void main() { gl_Position = mvp * vec4(in_pos, 1.0); }
"""

FACE_ID = """
#version 330
uniform int object_id;
out vec4 frag_color;
void main() {  // face index + 1 in r, g, b (24 bits); alpha 1 marks the object
    int id = gl_PrimitiveID + 1;
    frag_color = vec4(float(id & 255) / 255.0, float((id >> 8) & 255) / 255.0, float((id >> 16) & 255) / 255.0,
                      float(object_id + 1) / 255.0);
}
"""


def defines(n_lights: int | None, shininess: float | None = None, *, per_vertex: bool = False,
            emphasis: bool = False, suppress: bool = False, specular_eye: bool = False) -> tuple[str, ...]:
    """The ``#define`` set of one variant: ``n_lights`` None for the generic light loop, ``shininess``
    None for the material test at run time, ``specular_eye`` for a specular term seen from
    ``spec_eye`` instead of the eye (:mod:`cave.model.disparity`). Equal arguments give an equal
    tuple (the program cache key)."""
    out = [] if n_lights is None else [f"N_LIGHTS {int(n_lights)}"]
    if shininess is not None:
        out.append("SHININESS_ZERO" if shininess == 0 else "SHININESS_POSITIVE")
    out += [name for name, on in (("PER_VERTEX", per_vertex), ("EMPHASIS", emphasis), ("SUPPRESS", suppress),
                                  ("SPECULAR_EYE", specular_eye)) if on]  # fmt: skip
    return tuple(out)


def source(template: str, defines: tuple[str, ...] = ()) -> str:
    """``template`` with the shading code and ``defines`` in (``MAX_LIGHTS`` always defined)."""
    head, rest = template.strip().split("\n", 1)
    lines = [f"#define MAX_LIGHTS {MAX_LIGHTS}", *(f"#define {d}" for d in defines)]
    return head + "\n" + "".join(line + "\n" for line in lines) + rest.replace("SHADING", SHADING)


COPY_VERTEX = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""

COPY_FRAGMENT = """
#version 330
uniform sampler2D image;
uniform ivec2 origin;        // the viewport's lower-left corner, window pixels
out vec4 frag_color;
void main() { frag_color = texelFetch(image, ivec2(gl_FragCoord.xy) - origin, 0); }  // 1:1, no filtering
"""
