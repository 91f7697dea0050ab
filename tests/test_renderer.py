"""The moderngl renderer on a headless EGL context, and the CPU renderer beside it."""
import numpy as np
import pytest
from PIL import Image

from ebd.jobs import deforming
from ebd.project.document import load_project
from ebd.render.cpu_renderer import CpuRenderer
from ebd.render.renderer import MeshRenderer, unpremultiply
from ebd.resources import resource_dir, shader_source
from ebd.solver.grid import make_grid

from .conftest import ROOT


def psnr(a, b):
    mse = np.mean((a[..., :3].astype(float) - b[..., :3].astype(float)) ** 2)
    return 10 * np.log10(255.0 ** 2 / max(mse, 1e-12))


@pytest.fixture(params=["gpu", "cpu"])
def renderer(request, gl_context):
    return MeshRenderer(gl_context) if request.param == "gpu" else CpuRenderer()


@pytest.mark.parametrize("name", sorted(p.name for p in resource_dir("shaders").iterdir()
                                         if p.name.endswith((".vert", ".frag"))))
def test_every_shader_compiles(gl_context, name):
    kind = "vertex_shader" if name.endswith(".vert") else "fragment_shader"
    partner = name[:-5] + (".frag" if kind == "vertex_shader" else ".vert")
    if not (resource_dir("shaders") / partner).is_file():  # shares flat.vert
        partner = "flat" + partner[-5:]
    sources = {kind: shader_source(name),
               ("fragment_shader" if kind == "vertex_shader" else "vertex_shader"):
               shader_source(partner)}
    prog = gl_context.program(**sources)
    assert prog.glo > 0
    prog.release()


def test_identity_mesh_reproduces_the_input(renderer, sample_images):
    img = sample_images["chelsea.png"]
    h, w = img.shape[:2]
    g = make_grid(w, h, 16)
    renderer.set_image(img)
    renderer.set_mesh(g.rest, g.triangles())
    out = renderer.render((w, h))
    assert out.shape == img.shape
    assert psnr(out, img) > 40


@pytest.mark.parametrize("size", [(225, 150), (300, 300), (700, 420)])
def test_uniform_resize_matches_pillow(renderer, sample_images, size):
    img = sample_images["coffee.jpg"]
    h, w = img.shape[:2]
    g = make_grid(w, h, 16)
    renderer.set_image(img)
    renderer.set_mesh(g.rest, g.triangles(), g.rest * np.array([size[0] / w, size[1] / h]))
    out = renderer.render(size)
    ref = np.asarray(Image.fromarray(img).resize(size, Image.BICUBIC))
    assert psnr(out, ref) > 30


def test_borders_lie_on_the_output_edges(renderer):
    """A mesh covering the target leaves no transparent pixel on any edge."""
    img = np.full((40, 60, 4), 200, np.uint8)
    img[..., 3] = 255
    g = make_grid(60, 40, 16)
    renderer.set_image(img)
    renderer.set_mesh(g.rest, g.triangles(), g.rest * np.array([97 / 60, 31 / 40]))
    out = renderer.render((97, 31))
    assert out.shape == (31, 97, 4)
    assert (out[..., 3] == 255).all()
    assert (np.abs(out[..., :3].astype(int) - 200) <= 1).all()


def test_unpremultiply_restores_colour():
    px = np.array([[[50, 25, 0, 128]]], np.uint8)
    assert np.abs(unpremultiply(px)[0, 0, :3].astype(int) - [100, 50, 0]).max() <= 1


def test_cpu_renderer_draws_what_the_gpu_draws(gl_context):
    """A deformed object over the inpainted original, antialiased, with rows of partial
    transparency: the CPU warp matches the GPU (at half size less closely, where the GPU
    filters through mipmaps and the CPU by supersampling)."""
    job = deforming.solve_project(load_project(ROOT / "assets" / "rocket-bend.ebd.json"))
    image = job.image.copy()
    image[::7, :, 3] = 96  # rows of partial transparency
    pictures = []
    for r in (MeshRenderer(gl_context), CpuRenderer()):
        r.set_image(image)
        r.set_mesh(job.mesh.points, job.mesh.triangles, job.result.vertices)
        pictures.append([r.render((640, 427), job.prepared.background, samples=4),
                         r.render((320, 214), None, samples=4, zoom=0.5)])
    for (gpu, cpu), least_db in zip(zip(*pictures), (45, 35)):
        assert gpu.shape == cpu.shape
        assert psnr(gpu, cpu) > least_db
        assert np.abs(gpu[..., 3].astype(int) - cpu[..., 3]).mean() < 2


def premultiplied(rgba):
    """Colours times alpha (what a grey level of the framebuffer means at the outline)."""
    out = rgba.astype(float)
    out[..., :3] *= out[..., 3:4] / 255.0
    return out


@pytest.fixture(scope="module")
def bent_rocket():
    """The sample deformation, solved once (its image, mesh, vertices and vacated patch)."""
    return deforming.solve_project(load_project(ROOT / "assets" / "rocket-bend.ebd.json"))


@pytest.mark.parametrize("case", ["resize", "over the original", "antialiased", "zoomed"])
def test_a_tiled_render_equals_one_render(gl_context, bent_rocket, sample_images, case):
    """Small tiles (forced; 1024 px by default) give the picture of one framebuffer: the
    same viewport shifted per tile, so pixels differ only by the driver's tile-relative
    rounding: by at most one grey level, in a few pixels."""
    job = bent_rocket
    renderer = MeshRenderer(gl_context)
    if case == "resize":
        g = make_grid(600, 400, 16)
        renderer.set_image(sample_images["coffee.jpg"])
        renderer.set_mesh(g.rest, g.triangles(), g.rest * [1.5, 1.0] + np.sin(g.rest) * 2)
        args = dict(size=(900, 400))
    else:
        renderer.set_image(job.image)
        renderer.set_mesh(job.mesh.points, job.mesh.triangles, job.result.vertices)
        args = {"over the original": dict(size=(640, 427), background=job.prepared.vacated),
                "antialiased": dict(size=(640, 427), samples=4),
                "zoomed": dict(size=(960, 640), samples=4, zoom=1.5)}[case]
    whole = premultiplied(renderer.render(**args))
    for side in (64, 250):
        renderer.tile_side = side
        tiled = premultiplied(renderer.render(**args))
        assert tiled.shape == whole.shape
        differ = np.abs(tiled - whole).max(axis=2)
        assert differ.max() <= 1.5  # a grey level, and the rounding of the straight alpha
        assert np.count_nonzero(differ > 0.5) <= 5e-4 * differ.size


@pytest.mark.parametrize("samples", [0, 4])
def test_a_patch_background_draws_the_whole_background(gl_context, bent_rocket, samples):
    """The image's own texture and the inpainted patch over it give the picture of the
    whole inpainted image, pixel for pixel (at the image's size, as ``ebd deform`` draws;
    zoomed, nearest texels tie and either may be taken)."""
    job = bent_rocket
    patch = job.prepared.vacated
    assert patch.pixels.shape[0] * patch.pixels.shape[1] < 0.2 * job.image[..., 0].size
    image = job.image.copy()
    image[::7, :, 3] = 96  # rows of partial transparency: the patch replaces, not blends
    for r in (MeshRenderer(gl_context), CpuRenderer()):
        r.set_image(image)
        r.set_mesh(job.mesh.points, job.mesh.triangles, job.result.vertices)
        assert np.array_equal(r.render((640, 427), patch, samples),
                              r.render((640, 427), patch.applied_to(image), samples))


def test_a_tiled_cpu_render_equals_one_render(bent_rocket):
    job = bent_rocket
    renderer = CpuRenderer()
    renderer.set_image(job.image)
    renderer.set_mesh(job.mesh.points, job.mesh.triangles, job.result.vertices)
    renderer.tile_side = 10_000
    whole = renderer.render((640, 427), job.prepared.background, samples=4).astype(int)
    renderer.tile_side = 96
    tiled = renderer.render((640, 427), job.prepared.background, samples=4)
    # the maps are computed relative to each tile, so remap's 1/32 px can round otherwise:
    # a sample moves by 1/32 px, at most 255/32 grey levels across the sharpest edge
    differ = np.abs(tiled - whole).max(axis=2)
    assert differ.max() <= 8
    assert np.count_nonzero(differ) <= 1e-4 * differ.size
