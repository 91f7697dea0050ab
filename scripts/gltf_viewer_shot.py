"""A picture of a glTF export as a viewer plays it: three.js (its GLTFLoader and
AnimationMixer, installed by scripts/setup.sh into .tools/) in headless Chromium,
served from this machine only, at the given animation times side by side.

    .venv/bin/python -m scripts.gltf_viewer_shot SCENE.glb OUT.jpg [--times 0,0.5,1]
        [--tile 240x360]

Needs node's npm (for three) and Chromium (Debian: apt-get install chromium).
"""
from __future__ import annotations

import argparse
import base64
import http.server
import io
import json
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
THREE = ROOT / ".tools" / "node_modules" / "three"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
                  "--enable-unsafe-swiftshader", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]

PAGE = """<!doctype html><html><body style="margin:0">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js",
                                      "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from "three";
import {GLTFLoader} from "three/addons/loaders/GLTFLoader.js";
const [times, w, h] = [TIMES, TILE_W, TILE_H];
const post = (body) => fetch("/result", {method: "POST", body});
try {
  const gltf = await new GLTFLoader().loadAsync("/scene.glb");
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xffffff);
  scene.add(gltf.scene);
  const mixer = new THREE.AnimationMixer(gltf.scene);
  for (const clip of gltf.animations) mixer.clipAction(clip).play();
  const box = new THREE.Box3();
  for (const t of times) {
    mixer.setTime(t);
    gltf.scene.updateMatrixWorld(true);
    box.expandByObject(gltf.scene, true);
  }
  const centre = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3());
  const half = Math.max(size.x / 2 * h / w, size.y / 2) * 1.1;
  const camera = new THREE.OrthographicCamera(-half * w / h, half * w / h, half, -half, 0.01, 10);
  camera.position.set(centre.x, centre.y, 1);
  const renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true});
  renderer.setPixelRatio(1);
  renderer.setSize(w * times.length, h);
  renderer.setScissorTest(true);
  times.forEach((t, k) => {
    mixer.setTime(t);
    renderer.setViewport(k * w, 0, w, h);
    renderer.setScissor(k * w, 0, w, h);
    renderer.render(scene, camera);
  });
  await post(renderer.domElement.toDataURL("image/png"));
} catch (error) {
  await post("error: " + error);
}
</script></body></html>"""


def serve(glb: Path, page: str, result: dict) -> http.server.ThreadingHTTPServer:
    """A server on 127.0.0.1 (a free port) of the page, the scene and three.js; the page's
    POST lands in ``result``."""

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            path = self.path.split("?")[0]
            if path == "/":
                body, kind = page.encode(), "text/html"
            elif path == "/scene.glb":
                body, kind = glb.read_bytes(), "model/gltf-binary"
            elif path.startswith("/three/") and ".." not in path:
                body, kind = (THREE / path[len("/three/"):]).read_bytes(), "text/javascript"
            else:
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def do_POST(self) -> None:
            result["body"] = self.rfile.read(int(self.headers["Content-Length"])).decode()
            self.send_response(204)
            self.end_headers()
            result["done"].set()

        def log_message(self, *args) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("glb", type=Path)
    parser.add_argument("out", type=Path, help="the picture (PNG or JPEG)")
    parser.add_argument("--times", default="0", help="animation times in seconds, a,b,...")
    parser.add_argument("--tile", default="240x360", help="each time's picture, WxH")
    args = parser.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        sys.exit("gltf_viewer_shot: needs Chromium (Debian: apt-get install chromium)")
    if not THREE.is_dir():
        sys.exit("gltf_viewer_shot: three.js is not in .tools/: run bash scripts/setup.sh")
    times = [float(t) for t in args.times.split(",")]
    w, h = (int(v) for v in args.tile.lower().split("x"))
    page = (PAGE.replace("TIMES", json.dumps(times)).replace("TILE_W", str(w))
            .replace("TILE_H", str(h)))
    result = {"done": threading.Event()}
    server = serve(args.glb, page, result)
    with tempfile.TemporaryDirectory() as profile:
        browser = subprocess.Popen(
            [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
             f"--window-size={w * len(times)},{h}",
             f"http://127.0.0.1:{server.server_address[1]}/"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            finished = result["done"].wait(120)
        finally:
            browser.terminate()
            browser.wait(30)
            server.shutdown()
    body = result.get("body", "")
    if not finished or not body.startswith("data:image/png;base64,"):
        sys.exit(f"gltf_viewer_shot: the viewer gave no picture ({body or 'timed out'})")
    picture = Image.open(io.BytesIO(base64.b64decode(body.split(",", 1)[1]))).convert("RGB")
    jpeg = args.out.suffix.lower() in (".jpg", ".jpeg")
    picture.save(args.out, **({"quality": 90} if jpeg else {}))
    print(f"{args.out}: {picture.width}x{picture.height}, times {times}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
