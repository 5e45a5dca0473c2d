"""Offscreen renderer: moderngl on EGL (Mesa llvmpipe without a GPU) -> RGB, metric depth, instance mask.

One frame = sky pass (gradient + sun glow, per-pixel ray), textured mip-mapped ground, then all objects (static
geometry in one draw, each rotor with its own model matrix), Lambert lighting ``ambient + diffuse*max(n.s, 0)``,
optional exponential haze, exposure gain. Colour goes to attachment 0 (RGBA8), the instance id to attachment 1
(R32I), depth to a depth buffer linearised to ``x_c`` (metres along the optical axis; +inf where only sky).

The camera is the body frame (paper Remark 1); :mod:`sitl.camera.pinhole` holds the projection.
Settings chosen for speed on two cores: back-face culling on, trilinear mipmaps, no anisotropy, no MSAA,
``read_into`` for the read-back; ``LP_NUM_THREADS`` (llvmpipe threads) is read at context creation.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from configs.camera import CameraConfig
from configs.world import World
from sitl.camera import labels as L
from sitl.camera import pinhole
from sitl.world import ground as G
from sitl.world import turbine as T
from sitl.world.scene import Scene, build_scene


class RendererUnavailable(RuntimeError):
    """No OpenGL 3.3 context could be created offscreen (EGL)."""


APT_HINT = ("install the system packages libegl1 libgl1 (Debian/Ubuntu: "
            "apt-get install -y --no-install-recommends libegl1 libgl1)")


@dataclass
class Frame:
    """One rendered frame: ``rgb`` (H,W,3) uint8 RGB; ``depth_m`` (H,W) float32 ``x_c`` in m (inf = sky; None
    if not read back); ``instance`` (H,W) int32 (0 = ground/sky); ``labels`` per visible instance; ``t_s``."""

    rgb: np.ndarray
    depth_m: np.ndarray | None
    instance: np.ndarray
    labels: list[L.Label] = field(default_factory=list)
    t_s: float = 0.0


_OBJ_VS = """
#version 330
uniform mat4 u_viewproj;
uniform mat4 u_model;
in vec3 in_pos; in vec3 in_nrm; in vec3 in_col; in int in_id;
out vec3 v_nrm; out vec3 v_col; out vec3 v_world; flat out int v_id;
void main() {
    vec4 w = u_model * vec4(in_pos, 1.0);
    v_world = w.xyz; v_nrm = mat3(u_model) * in_nrm; v_col = in_col; v_id = in_id;
    gl_Position = u_viewproj * w;
}
"""

_SHADE = """
uniform vec3 u_sun; uniform float u_ambient; uniform float u_diffuse; uniform float u_exposure;
uniform vec3 u_cam; uniform float u_haze; uniform vec3 u_haze_col;
vec3 finish(vec3 albedo, vec3 n, vec3 world) {
    float l = u_ambient + u_diffuse * max(dot(normalize(n), u_sun), 0.0);
    vec3 c = albedo * l;
    float k = 1.0 - exp(-u_haze * length(world - u_cam));
    return clamp(mix(c, u_haze_col, k) * u_exposure, 0.0, 1.0);
}
"""

_OBJ_FS = """
#version 330
""" + _SHADE + """
in vec3 v_nrm; in vec3 v_col; in vec3 v_world; flat in int v_id;
layout(location = 0) out vec4 f_col; layout(location = 1) out int f_id;
void main() { f_col = vec4(finish(v_col, v_nrm, v_world), 1.0); f_id = v_id; }
"""

_GROUND_VS = """
#version 330
uniform mat4 u_viewproj;
in vec2 in_ne;
out vec3 v_world;
void main() { v_world = vec3(in_ne, 0.0); gl_Position = u_viewproj * vec4(in_ne, 0.0, 1.0); }
"""

_GROUND_FS = """
#version 330
""" + _SHADE + """
uniform sampler2D u_tex; uniform float u_scale;
in vec3 v_world;
layout(location = 0) out vec4 f_col; layout(location = 1) out int f_id;
void main() {
    // two samples at different scales and orientations hide the repeat of the tile
    vec3 a = texture(u_tex, v_world.xy / u_scale).rgb;
    vec2 p2 = mat2(0.8, -0.6, 0.6, 0.8) * v_world.xy / (u_scale * 5.3) + vec2(0.37, 0.61);
    vec3 b = texture(u_tex, p2).rgb;
    vec3 albedo = mix(a, b, 0.55);
    f_col = vec4(finish(albedo, vec3(0.0, 0.0, -1.0), v_world), 1.0); f_id = 0;
}
"""

_SKY_VS = """
#version 330
in vec2 in_xy;
void main() { gl_Position = vec4(in_xy, 1.0, 1.0); }  // on the far plane
"""

_SKY_FS = """
#version 330
uniform mat3 u_pix2ned;   // (u, v, 1) -> ray direction in NED
uniform vec3 u_zenith; uniform vec3 u_horizon; uniform vec3 u_sun; uniform float u_exposure;
uniform float u_haze_sky;
layout(location = 0) out vec4 f_col; layout(location = 1) out int f_id;
void main() {
    vec3 d = normalize(u_pix2ned * vec3(gl_FragCoord.x - 0.5, gl_FragCoord.y - 0.5, 1.0));
    float el = asin(clamp(-d.z, -1.0, 1.0));
    float t = pow(clamp(el / 1.5708, 0.0, 1.0), 0.55);
    vec3 c = mix(u_horizon, u_zenith, t * (1.0 - u_haze_sky));
    if (el < 0.0) c = u_horizon * 0.92;
    float s = max(dot(d, u_sun), 0.0);
    c += vec3(1.0, 0.95, 0.8) * (0.5 * pow(s, 400.0) + 0.18 * pow(s, 12.0));
    f_col = vec4(clamp(c * u_exposure, 0.0, 1.0), 1.0); f_id = 0;
}
"""


def _f4(m: np.ndarray) -> bytes:
    """Row-major numpy matrix -> column-major float32 bytes for a GLSL uniform."""
    return np.ascontiguousarray(np.asarray(m, np.float64).T, dtype=np.float32).tobytes()


def sun_direction_ned(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector from the scene towards the sun (NED)."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])


def create_context(threads: int | None = None):
    """A standalone moderngl context on EGL, or :class:`RendererUnavailable` naming the packages to install."""
    if threads is not None:
        os.environ["LP_NUM_THREADS"] = str(int(threads))
    try:
        import moderngl
    except Exception as exc:  # pragma: no cover - moderngl is a dependency
        raise RendererUnavailable(f"cannot import moderngl ({exc}); pip install moderngl glcontext") from exc
    try:
        ctx = moderngl.create_context(standalone=True, backend="egl", require=330)
    except Exception as exc:
        raise RendererUnavailable(f"cannot create an offscreen OpenGL 3.3 context on EGL ({exc}); {APT_HINT}") from exc
    return ctx


class Renderer:
    """Render a :class:`World` from a camera on the body. ``render(pos_ned_m, q_wxyz, t_s) -> Frame``.

    Not thread-safe: use it from the thread that created it (the GL context is current there).
    """

    def __init__(self, world: World, camera: CameraConfig, threads: int | None = None,
                 occlusion_threshold: float = 0.9) -> None:
        import moderngl

        self.camera = camera
        self.occlusion_threshold = occlusion_threshold
        self.ctx = create_context(threads)
        self.renderer_info = f"{self.ctx.info.get('GL_RENDERER', '?')} | {self.ctx.info.get('GL_VERSION', '?')}"
        W, H = camera.width, camera.height
        ctx = self.ctx
        try:
            self._rb_col = ctx.renderbuffer((W, H), components=4)
            self._rb_id = ctx.renderbuffer((W, H), components=1, dtype="i4")
            self._rb_depth = ctx.depth_renderbuffer((W, H))
            self.fbo = ctx.framebuffer(color_attachments=[self._rb_col, self._rb_id], depth_attachment=self._rb_depth)
            self._prog_obj = ctx.program(vertex_shader=_OBJ_VS, fragment_shader=_OBJ_FS)
            self._prog_ground = ctx.program(vertex_shader=_GROUND_VS, fragment_shader=_GROUND_FS)
            self._prog_sky = ctx.program(vertex_shader=_SKY_VS, fragment_shader=_SKY_FS)
        except Exception as exc:
            raise RendererUnavailable(f"the OpenGL context cannot create the frame buffer or shaders ({exc})") from exc
        self._sky_vao = ctx.vertex_array(
            self._prog_sky, [(ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], np.float32).tobytes()), "2f", "in_xy")])
        self._P = pinhole.projection_matrix(camera)
        self._K = np.array([[camera.fx, 0, camera.cx], [0, camera.fy, camera.cy], [0, 0, 1.0]])
        # (u, v, 1) -> camera-frame ray (1, (u - cx)/fx, (v - cy)/fy): K^-1 then reorder (y_c, z_c, x_c) -> x, y, z
        self._Kinv = np.array([[0, 0, 1.0], [1, 0, 0], [0, 1, 0]]) @ np.linalg.inv(self._K)
        self._self_test()
        self._gl_objects: list = []
        self.set_world(world)

    # --- set-up ---
    def _self_test(self) -> None:
        """Clear to a known colour and read it back: a context that draws nothing must fail here, not later."""
        self.fbo.use()
        self.fbo.clear(0.25, 0.5, 0.75, 1.0, depth=1.0)
        px = np.frombuffer(self.fbo.read(viewport=(0, 0, 1, 1), components=3, attachment=0), np.uint8)
        if not np.allclose(px.astype(int), [64, 128, 191], atol=2):
            raise RendererUnavailable(f"the OpenGL context returned {px.tolist()} for a known clear colour; "
                                      f"renderer {self.renderer_info}")

    def _release_world(self) -> None:
        for o in self._gl_objects:
            o.release()
        self._gl_objects = []

    def set_world(self, world: World, scene: Scene | None = None) -> None:
        """Build (or rebuild) the GPU buffers for ``world`` (meshes, ground texture, lighting)."""
        import moderngl

        ctx = self.ctx
        ctx.__enter__()
        self._release_world()
        self.world = world
        self.scene = scene if scene is not None else build_scene(world)
        # static geometry: one interleaved buffer, instance by instance (draw ranges for silhouette passes)
        chunks, ids, self._ranges = [], [], {}
        first = 0
        for inst in self.scene.instances:
            n = len(inst.static.pos)
            chunks.append(inst.static.interleaved())
            ids.append(np.full(n, inst.id, np.int32))
            self._ranges[inst.id] = (first, n)
            first += n
        self._n_static = first
        self._static_vao = None
        if first:
            data = np.concatenate(chunks)
            rec = np.zeros(first, dtype=[("v", np.float32, 9), ("i", np.int32)])
            rec["v"] = data
            rec["i"] = np.concatenate(ids)
            vbo = ctx.buffer(rec.tobytes())
            self._static_vao = ctx.vertex_array(
                self._prog_obj, [(vbo, "3f 3f 3f 1i", "in_pos", "in_nrm", "in_col", "in_id")])
            self._gl_objects += [vbo, self._static_vao]
        self._rotors = []
        for inst in self.scene.instances:
            if inst.rotor is None:
                continue
            n = len(inst.rotor.pos)
            rec = np.zeros(n, dtype=[("v", np.float32, 9), ("i", np.int32)])
            rec["v"] = inst.rotor.interleaved()
            rec["i"] = inst.id
            vbo = ctx.buffer(rec.tobytes())
            vao = ctx.vertex_array(self._prog_obj, [(vbo, "3f 3f 3f 1i", "in_pos", "in_nrm", "in_col", "in_id")])
            self._rotors.append((inst, vao))
            self._gl_objects += [vbo, vao]
        g = world.ground
        half = g.size_m / 2.0
        quad = np.array([-half, -half, half, -half, half, half, -half, -half, half, half, -half, half], np.float32)
        gvbo = ctx.buffer(quad.tobytes())
        self._ground_vao = ctx.vertex_array(self._prog_ground, [(gvbo, "2f", "in_ne")])
        tex_img = G.texture(g, world.seed)
        self._tex = ctx.texture(tex_img.shape[1::-1], 3, np.ascontiguousarray(tex_img).tobytes())
        self._tex.repeat_x = self._tex.repeat_y = True
        self._tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        self._tex.build_mipmaps()
        self._gl_objects += [gvbo, self._ground_vao, self._tex]
        self.set_appearance()

    def set_appearance(self, exposure: float | None = None) -> None:
        """Push the world's light, sky and haze (and an exposure gain overriding ``light.exposure``) to shaders."""
        self.ctx.__enter__()
        w = self.world
        sun = sun_direction_ned(w.light.sun_azimuth_deg, w.light.sun_elevation_deg)
        to_sun = sun  # Lambert needs the unit vector towards the sun
        haze_col = w.haze.color if w.haze.color is not None else w.sky.horizon
        expo = w.light.exposure if exposure is None else exposure
        for p in (self._prog_obj, self._prog_ground):
            p["u_sun"].value = tuple(to_sun)
            p["u_ambient"].value = w.light.ambient
            p["u_diffuse"].value = w.light.diffuse
            p["u_exposure"].value = expo
            p["u_haze"].value = w.haze.density_per_m
            p["u_haze_col"].value = tuple(haze_col)
        self._prog_ground["u_scale"].value = w.ground.texture_scale_m
        self._prog_ground["u_tex"].value = 0
        s = self._prog_sky
        s["u_zenith"].value = tuple(w.sky.zenith)
        s["u_horizon"].value = tuple(w.sky.horizon)
        s["u_sun"].value = tuple(to_sun)
        s["u_exposure"].value = expo
        s["u_haze_sky"].value = min(1.0, w.haze.density_per_m * 300.0)

    # --- drawing ---
    def _draw(self, pos_ned_m, q_wxyz, t_s: float, only: int | None = None,
              region: tuple[int, int, int, int] | None = None) -> None:
        import moderngl

        ctx = self.ctx
        ctx.__enter__()  # make this context current: other renderers may live in the same thread
        V = pinhole.view_matrix(pos_ned_m, q_wxyz)
        VP = self._P @ V
        vp = _f4(VP)
        self.fbo.use()
        ctx.viewport = (0, 0, self.camera.width, self.camera.height)
        if region is None:
            ctx.scissor = None
            self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        else:  # silhouette passes touch only their region (clear and draw)
            i0, j0, i1, j1 = region
            vpr = (i0, j0, i1 - i0 + 1, j1 - j0 + 1)
            self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0, viewport=vpr)
            ctx.scissor = vpr
        cam = tuple(float(c) for c in pos_ned_m)
        # objects first, then the ground, then the sky where nothing was drawn: early depth rejection saves the
        # ground and sky shading of every covered pixel (the picture is the same in any order)
        ctx.depth_func = "<"
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.front_face = "cw"  # the clip matrix maps (y_c, z_c, x_c) to NDC: outward CCW faces appear CW
        p = self._prog_obj
        p["u_viewproj"].write(vp)
        p["u_cam"].value = cam
        p["u_model"].write(_f4(np.eye(4)))
        if self._static_vao is not None:
            if only is None:
                self._static_vao.render(moderngl.TRIANGLES, vertices=self._n_static)
            else:
                first, n = self._ranges[only]
                if n:
                    self._static_vao.render(moderngl.TRIANGLES, vertices=n, first=first)
        for inst, vao in self._rotors:
            if only is not None and inst.id != only:
                continue
            p["u_model"].write(_f4(T.rotor_model_matrix(inst.source, t_s)))
            vao.render(moderngl.TRIANGLES)
        if only is None:
            ctx.disable(moderngl.CULL_FACE)
            self._prog_ground["u_viewproj"].write(vp)
            self._prog_ground["u_cam"].value = cam
            self._tex.use(0)
            self._ground_vao.render(moderngl.TRIANGLES)
            ctx.depth_func = "<="  # the sky lies on the far plane: only where the depth is still cleared
            R = V[:3, :3].T  # camera -> NED
            self._prog_sky["u_pix2ned"].write(_f4(R @ self._Kinv))
            self._sky_vao.render(moderngl.TRIANGLES)
            ctx.depth_func = "<"
        ctx.scissor = None

    def render(self, pos_ned_m, q_wxyz, t_s: float = 0.0, with_labels: bool = True,
               with_depth: bool = True) -> Frame:
        """Render the world from the camera at ``pos_ned_m`` (NED, m), attitude ``q_wxyz`` (body->NED), at
        simulator time ``t_s`` (s since boot; sets the rotor angles). Returns a :class:`Frame`.
        ``with_depth=False`` skips the depth read-back (``Frame.depth_m`` is then None; saves ~1.5 ms)."""
        pos = np.asarray(pos_ned_m, float)
        q = np.asarray(q_wxyz, float)
        if pos.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
            raise ValueError(f"render needs a finite pos_ned_m (3,) and q_wxyz (4,), got {pos!r}, {q!r}")
        nq = float(np.linalg.norm(q))
        if not 0.5 < nq < 1.5:
            raise ValueError(f"q_wxyz must be a unit quaternion, |q| = {nq}")
        q = q / nq
        self._draw(pos, q, t_s)
        W, H = self.camera.width, self.camera.height
        rgb = np.empty((H, W, 3), np.uint8)
        self.fbo.read_into(rgb, components=3, attachment=0)
        if not rgb[::40, ::40].any():  # the sky alone is never black: a context that stopped drawing
            raise RendererUnavailable(f"the renderer returned a black frame ({self.renderer_info})")
        inst = np.empty((H, W), np.int32)
        self.fbo.read_into(inst, components=1, attachment=1, dtype="i4")
        depth = None
        if with_depth:
            d = np.empty((H, W), np.float32)
            self.fbo.read_into(d, components=1, attachment=-1, dtype="f4")
            depth = pinhole.depth_from_window(d, self.camera, out=d)
        frame = Frame(rgb, depth, inst, [], float(t_s))
        if with_labels:
            frame.labels = L.make_labels(self.scene, self.camera, pos, q, t_s, inst, self._silhouette_pixels,
                                         self.occlusion_threshold, depth)
        return frame

    def _silhouette_pixels(self, pos, q, t_s: float, inst_id: int, box: tuple[int, int, int, int]) -> int:
        """Pixels instance ``inst_id`` covers inside ``box`` (i0, j0, i1, j1 inclusive) when drawn alone."""
        self._draw(pos, q, t_s, only=inst_id, region=box)
        i0, j0, i1, j1 = box
        w, h = i1 - i0 + 1, j1 - j0 + 1
        buf = np.empty((h, w), np.int32)
        self.fbo.read_into(buf, viewport=(i0, j0, w, h), components=1, attachment=1, dtype="i4")
        return int(np.count_nonzero(buf == inst_id))

    def close(self) -> None:
        """Release the GL objects and the context."""
        if getattr(self, "ctx", None) is None:
            return
        self.ctx.__enter__()
        self._release_world()
        self.ctx.release()
        self.ctx = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
