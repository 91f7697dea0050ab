"""Every size and value cap, in one place.

Inputs are checked against these before anything is allocated for them; a
refusal names the numbers. The figures in the comments were measured on a
2-core machine with 24 GB of memory.
"""

#: Triangles in one mesh. The editor re-meshes and re-factors live, and the
#: deformation solver's memory grows with the mesh.
MAX_TRIANGLES = 600_000
#: Memory a deformation needs per mesh vertex: its operators, factorisation and a solve
#: took 2.8 KB a vertex at 55k and 170k vertices; a mesh whose estimate times this
#: exceeds the machine's available memory is refused before it is made.
DEFORM_BYTES_PER_VERTEX = 4_000
#: Steiner points Triangle may add to a contour's points (its ``S`` switch), so a
#: sliver stops at this many instead of taking all memory. A quality mesh has about
#: half as many vertices as triangles; reaching the cap takes Triangle about 0.1 s.
MAX_STEINER_POINTS = MAX_TRIANGLES // 2
#: Points of one contour. A 10,000-point contour is validated in milliseconds.
MAX_CONTOUR_POINTS = 20_000
#: Entries of the dense columns a deformation keeps to change its handle set without a
#: new factorisation (handles added or removed since the last one, times the free
#: vertices): 160 MB; past it the system is factored afresh.
MAX_SCHUR_ENTRIES = 20_000_000
#: Handles of a project, all objects together (each one is a constrained mesh vertex).
MAX_HANDLES = 1_000
#: Objects of one project (each is meshed, factored and solved on its own), and holes
#: of one object.
MAX_OBJECTS = 64
MAX_HOLES = 256
#: Vertices of a resize grid, all pyramid levels' finest one: 250,000 vertices took
#: 0.85 GB and 5.5 s to precompute, so the cap is about 1.7 GB and 11 s.
MAX_GRID_VERTICES = 500_000
#: The largest coordinate, in pixels, a contour or handle may have: far beyond any
#: image, and small enough that areas, distances and Triangle's arithmetic stay finite
#: (a handle at 1e200 gave shapely's nearest-edge search an infinite distance and a
#: garbage index, and Triangle crashed on what followed).
MAX_COORDINATE = 1e9
#: Contour and handle coordinates are rounded to multiples of this (about 1e-6 px)
#: before meshing: Triangle's quality refinement crashed (a segmentation fault) on
#: subnormal coordinates such as 5e-324. Exact for coordinates up to MAX_COORDINATE.
COORDINATE_STEP = 2.0 ** -20
#: Resizing's gamma and beta (defaults 2 and 20): far beyond any useful value, and
#: small enough that the local step's arithmetic cannot overflow (1e308 did).
MAX_GAMMA = 100.0
MAX_BETA = 10_000.0
#: Seam carving's work: seams moved times the larger image's pixels. It costs about
#: 15-20 ns per seam-pixel here, so the cap is about 5 minutes (a 64x48 image made
#: 426x3641 is 6e9, 90 s).
MAX_SEAM_WORK = 2e10
#: The largest output side a resize accepts (the renderer's own limit and
#: ``MAX_OUTPUT_PIXELS`` are checked too).
MAX_SIDE = 16384
#: Side (px) of the tiles a picture is rendered in, so that an output of any size up to
#: ``MAX_OUTPUT_PIXELS`` stays under the framebuffer's own limit (the smaller one wins)
#: and in little graphics memory: a 4x multisampled tile is 16 MB. A 9000x4000 picture
#: took the same time in tiles of 1024 to 16384 px here.
RENDER_TILE_SIDE = 1024
#: The same for the CPU renderer (without OpenGL), which holds about 50 bytes for each
#: pixel of a tile's canvas (2x supersampled: 64 MB).
CPU_RENDER_TILE_SIDE = 512
#: Peak memory of ``ebd resize`` and ``ebd deform`` (bytes): this much, plus so many a
#: pixel of the image and of the output picture, is an upper estimate of what was
#: measured (a 6000x4000 JPEG resized to 3000 to 12000 px wide: 185 MB, 20.5 bytes an
#: image pixel and 3.5-4 bytes an output pixel; deformed, 845 MB). Refused beforehand
#: where the machine has less available.
MEMORY_BASE_BYTES = 250_000_000
MEMORY_BYTES_PER_IMAGE_PIXEL = 24
MEMORY_BYTES_PER_OUTPUT_PIXEL = 8
#: Frames of one animation.
MAX_FRAMES = 10_000
#: Pixels of an output image or frame: Pillow's default decompression-bomb limit,
#: the largest picture ebd's image loader reads back.
MAX_OUTPUT_PIXELS = 89_478_485
#: Coordinates (targets, keyframes) may lie at most this many image widths (x) or
#: heights (y) outside the image: far enough for any drag, near enough that the
#: solver's arithmetic stays exact.
COORDINATE_MARGIN = 4.0
#: A project file's size in bytes.
MAX_PROJECT_BYTES = 64 * 1024 * 1024
#: Nesting of JSON arrays and objects (a project needs 6).
MAX_JSON_DEPTH = 32
#: Characters of one JSON number (a double needs at most 24).
MAX_JSON_NUMBER_CHARS = 40
#: Pixels of a vacated region that the deformation's background inpaints at full
#: resolution. OpenCV's Telea fill costs about 2 us a pixel here (a 24-megapixel photo's
#: object of 7 million pixels took 15 s); a larger region is filled at a reduced scale
#: first (``ebd.model.inpaint_vacated``).
MAX_INPAINT_PIXELS = 250_000
#: Pixels GrabCut segments (the selection and its margin are reduced to this many
#: first): its time grows with them, and with how alike object and background are (here,
#: on 2 busy cores: 0.17 s for the rocket of assets/rocket.jpg, 86,000 pixels; 2.5 s for
#: the cat of assets/chelsea.png, 135,000 pixels; 9.7 s for the cat enlarged to 650,000).
MAX_GRABCUT_PIXELS = 500_000
#: Pixels of the box (the vacated region and the image around it) that shift-map and FSR
#: fill from at full resolution: both cost about 15 us a box pixel (1.8 s at this cap;
#: benchmarks/bench_inpaint.py); a larger box is filled at a reduced scale and enlarged.
MAX_FILL_PIXELS = 120_000
#: Bytes of the per-frame vertex data a glTF or Spine export holds (12 bytes a vertex a
#: frame in glTF's morph targets and 4 a frame squared in their weights, 24 a vertex a
#: frame as Spine's JSON numbers): 256 MB, 48 frames of a 440,000-vertex scene, or
#: 8,000 frames of a glTF.
MAX_MESH_EXPORT_BYTES = 256_000_000
#: Frames of one video (packets counted before any is decoded): 9 hours at 30 fps.
MAX_VIDEO_FRAMES = 1_000_000
#: Bytes of the grids one shot's resize returns (frames times grid vertices times 16):
#: a cluster's worker sends them back whole.
MAX_SHOT_GRID_BYTES = 1_000_000_000
#: Bytes of the grids of one video in ``ebd batch``, all its shots' together: the worker
#: that draws and encodes it receives them whole (at 1920x1080 and 16 px cells, 134 KB a
#: frame: 15,000 frames, 8 minutes at 30 fps). ``ebd resize`` streams its grids instead.
MAX_BATCH_VIDEO_GRID_BYTES = 2_000_000_000
#: Images of one ``ebd batch``: its client holds each one's paths (about 400 bytes), so a
#: batch of this many takes about 1 GB there; a larger set is split into several batches.
MAX_BATCH_ITEMS = 2_000_000
#: Memory an animation export holds beyond its deformation (MEMORY_* above), per pixel of
#: a frame, whatever the frame count: frames stream to their encoder or files, so only a
#: few are in flight. Upper estimates of the peaks measured over 100 frames at 640x427 and
#: 1920x1281 (ebd and ffmpeg together): a GIF grew 23 bytes a frame pixel, PNG frames
#: less, an MP4 232 (x264's look-ahead holds some 40 frames); 1,000 GIF frames peaked
#: as 100 did.
EXPORT_BYTES_PER_FRAME_PIXEL = {"gif": 40, "mp4": 250, "png": 20}
#: Degrees of a project's angles (pinned handles, bones, their limits and keys): bounded so
#: that their arithmetic stays exact and finite.
MAX_ANGLE = 36_000.0
