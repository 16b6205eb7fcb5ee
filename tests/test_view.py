"""The 3D view: live in a real headless Chromium, a recording opened from disk, the server's
addresses, and its errors.

The browser tests need Debian's ``chromium`` (``apt-get install -y chromium``; ``scripts/test.sh``
installs it): without it they fail, they do not skip. WebGL runs on SwiftShader, in software.

Run as a script, this module saves the README's picture of the view::

    python tests/test_view.py docs/images/view.png
"""

from __future__ import annotations

import base64
import io
import os
import queue
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import umsgpack
from conftest import pose_of
from PIL import Image

from cosmos.observers.view import View, ViewError, exposure_warning

PROGRAMS = Path(__file__).resolve().parents[1] / "programs"
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run", "--disable-sync"]
LINKS = ["column", "upper_arm", "elbow", "forearm", "hand"]

#: Every node under /meshcat in the page's scene tree: path -> three.js type.
SCENE_JS = """() => {
    const root = viewer.scene_tree.children["meshcat"];
    const out = {};
    const walk = (node, path) => {
        out[path] = node.object.type;
        for (const [name, child] of Object.entries(node.children)) walk(child, path + "/" + name);
    };
    if (root !== undefined) walk(root, "");
    return out;
}"""

#: The world matrix of a node, by its path under /meshcat.
MATRIX_JS = """(path) => {
    let node = viewer.scene_tree.children["meshcat"];
    for (const name of path.split("/")) node = node.children[name];
    node.object.updateMatrixWorld(true);
    return Array.from(node.object.matrixWorld.elements);
}"""

#: Whether a node and its parents are visible, by its path under /meshcat.
VISIBLE_JS = """(path) => {
    let node = viewer.scene_tree.children["meshcat"];
    for (const name of path.split("/")) node = node.children[name];
    return node.object.visible;
}"""


def chromium() -> str:
    """Debian's chromium, or the test fails saying how to get it."""
    path = shutil.which("chromium") or "/usr/bin/chromium"
    if not os.access(path, os.X_OK):
        pytest.fail("the view's browser tests need Debian's chromium: apt-get install -y "
                    "chromium (scripts/test.sh installs it)")
    return path


@pytest.fixture(scope="module")
def browser() -> Iterator:
    from playwright.sync_api import sync_playwright

    executable = chromium()
    with sync_playwright() as playwright:
        instance = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        try:
            yield instance
        finally:
            instance.close()


def cosmos(*args: str, cwd: Path, **options) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "cosmos", *args], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **options)


def lines_of(stream) -> queue.Queue:
    """A queue that a thread fills with ``stream``'s lines (None at its end)."""
    lines: queue.Queue = queue.Queue()

    def pump() -> None:
        for line in stream:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    return lines


def wait_for_url(lines: queue.Queue, timeout: float = 30.0) -> tuple[str, list[str]]:
    """The URL the run printed as ``view: URL``, and what it printed before."""
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=deadline - time.monotonic())
        except queue.Empty:
            break
        if line is None:
            break
        seen.append(line)
        found = re.match(r"view: (http://\S+)", line)
        if found:
            return found[1], seen
    pytest.fail(f"no 'view: URL' line from cosmos run --view; it wrote {''.join(seen)!r}")


def open_page(browser, url: str):
    page = browser.new_page(viewport={"width": 960, "height": 640})
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(url)
    page.wait_for_function(
        "() => typeof viewer !== 'undefined' && viewer.scene_tree.children['meshcat'] "
        "!== undefined && viewer.scene_tree.children['meshcat'].children['obstacles'] "
        "!== undefined", timeout=20_000)
    page.errors = errors
    return page


def assert_scene(scene: dict) -> None:
    """The arm's links, its joints, and the obstacle 'post' with its margin, are drawn."""
    for link in LINKS:
        assert scene.get(f"/arm/{link}/<object>") == "Mesh", sorted(scene)
    assert sum(path.startswith("/arm/joint_") and path.endswith("<object>")
               for path in scene) == 5
    assert scene.get("/obstacles/post/body/<object>") == "Mesh", sorted(scene)
    assert scene.get("/obstacles/post/margin/<object>") == "Mesh"


def assert_not_blank(png: bytes) -> None:
    """The canvas holds the arm (light grey pixels) and the post (red), not only the sky."""
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    grey = (abs(r - g) < 20) & (abs(g - b) < 30) & (r > 110)  # the links' colour, lit
    red = (r > 120) & (r > g + 60) & (r > b + 60)  # the post
    colours = np.unique((r << 16) | (g << 8) | b).size
    assert grey.mean() > 0.01, f"the arm is not visible: {grey.mean():.2%} grey pixels"
    assert red.mean() > 0.002, f"the post is not visible: {red.mean():.2%} red pixels"
    assert colours > 500, f"the canvas looks blank: {colours} colours"


def canvas_png(page) -> bytes:
    return page.locator("canvas").first.screenshot()


def test_live_view_in_chromium(browser, tmp_path: Path) -> None:
    run = cosmos("run", str(PROGRAMS / "avoid_cylinder.cos"), "--view", "--view-wait", "30",
                 cwd=tmp_path)
    try:
        url, _ = wait_for_url(lines_of(run.stderr))
        assert url.startswith("http://127.0.0.1:")
        page = open_page(browser, url)  # the program starts when the page connects
        time.sleep(0.3)
        assert_scene(page.evaluate(SCENE_JS))
        first = np.array(page.evaluate(MATRIX_JS, "arm/forearm"))
        moved = 0.0
        for _ in range(50):  # (a loaded machine may start the run late: up to 10 s)
            time.sleep(0.2)
            second = np.array(page.evaluate(MATRIX_JS, "arm/forearm"))
            moved = float(np.abs(second - first).max())
            if moved > 0.01:
                break
        assert moved > 0.01, "the arm did not move in the view"
        png = canvas_png(page)
        (tmp_path / "view.png").write_bytes(png)
        assert_not_blank(png)
        assert not page.errors
        page.close()
        stdout, _ = run.communicate(timeout=60)
        assert run.returncode == 0
        assert "clear of the post" in stdout
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()


def recording(tmp_path: Path, program: str = "avoid_cylinder") -> Path:
    out = tmp_path / f"{program}.html"
    run = subprocess.run([sys.executable, "-m", "cosmos", "run", str(PROGRAMS / f"{program}.cos"),
                          "--record", str(out)], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert "view: http" not in run.stderr  # a recording needs no server
    return out


def test_recording_replays_from_disk(browser, tmp_path: Path) -> None:
    out = recording(tmp_path)
    assert out.stat().st_size < 3_000_000
    page = open_page(browser, out.as_uri())
    assert_scene(page.evaluate(SCENE_JS))
    duration = page.evaluate("() => { viewer.animator.pause(); return viewer.animator.duration; }")
    assert 3.0 < duration < 3.6  # the program's 3.4 s
    poses = {}
    for t in (0.2, 1.0, 2.0):
        page.evaluate("(t) => viewer.animator.seek(t)", t)
        poses[t] = np.array(page.evaluate(MATRIX_JS, "arm/forearm"))
    assert np.abs(poses[1.0] - poses[0.2]).max() > 0.01
    assert np.abs(poses[2.0] - poses[1.0]).max() > 0.01
    shown = []
    for t in np.arange(0.0, duration, 0.1):
        page.evaluate("(t) => viewer.animator.seek(t)", float(t))
        shown.append(page.evaluate(VISIBLE_JS, "force"))
    assert not shown[0] and any(shown), "the PUSH arrow is not shown during the push"
    page.evaluate("(t) => viewer.animator.seek(t)", 2.8)
    drawn(page)
    png = canvas_png(page)
    (tmp_path / "recording.png").write_bytes(png)
    assert_not_blank(png)
    assert not page.errors
    page.close()


def commands_of(html: Path) -> list[dict]:
    """The decoded Meshcat commands of a recording, in order."""
    text = html.read_text(encoding="utf-8")
    listing = text[text.rindex("for (const text of [") :].split("]) {")[0]
    blobs = re.findall(r'"([A-Za-z0-9+/=]+)"', listing)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def animation_of(html: Path) -> list[dict]:
    """The decoded ``set_animation`` command of a recording."""
    return next(c for c in commands_of(html) if c["type"] == "set_animation")["animations"]


def test_recording_follows_a_moving_obstacle_and_forget(tmp_path: Path) -> None:
    clips = {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]}
             for a in animation_of(recording(tmp_path, "moving_obstacle"))}
    ball = clips["/meshcat/obstacles/ball"]
    y = np.array([k["value"][1] for k in ball[".position"]])
    assert y[0] == pytest.approx(-0.45, abs=1e-3) and y[-1] == pytest.approx(0.30, abs=1e-3)
    assert np.all(np.diff(y) >= -1e-6)  # the SHIFT moves it one way
    visible = [(k["time"], k["value"]) for k in ball[".visible"]]
    assert visible[0][1] is False and visible[1][1] is True  # it appears after the first move
    assert visible[1][0] == pytest.approx(1.5, abs=0.1)
    assert visible[-1][1] is False  # FORGET
    forearm = np.array([k["value"] for k in clips["/meshcat/arm/forearm"][".position"]])
    assert np.ptp(forearm, axis=0).max() > 0.05  # it gave way


# -- surfaces and the contact force -------------------------------------------------------------


def contact_loop(robot) -> SimpleNamespace:
    """A servo loop as the view reads it, whose arm carries three surfaces and a contact force.

    As the simulator does: ``arm.surface_shapes`` maps a name to an obstacle-style row, and
    ``arm.contact_force`` is the force the surfaces exert on the tool (3,) [N], base frame.
    """
    from cosmos.control import OperationalSpaceController, TaskMode
    from cosmos.control import shapes as S

    turn = np.radians(30.0)
    about_z = np.array([[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0],
                        [0, 0, 1]])
    surfaces = {"table": S.obstacle_row("plane", (0, 0, 0.3), axis=(0, 0, 1)),
                "block": S.obstacle_row("box", (0.6, -0.2, 0.1), size=(0.2, 0.2, 0.2),
                                        rotation=about_z),
                "ball": S.obstacle_row("sphere", (0.5, 0.2, 0.4), radius=0.05)}
    arm = SimpleNamespace(q=robot.posture("home"), force=np.zeros(3), surface_shapes=surfaces,
                          contact_force=np.array([0.0, 0.0, 15.0]))
    return SimpleNamespace(controller=OperationalSpaceController(robot), arm=arm,
                           mode=TaskMode.POSE, rate=1000.0, t=0.0)


def test_a_recording_draws_the_surfaces_solid_and_the_contact_force_as_an_arrow(
        robot, tmp_path: Path) -> None:
    from scipy.spatial.transform import Rotation

    from cosmos.observers.view import CONTACT_SCALE

    loop = contact_loop(robot)
    tool = pose_of(robot, loop.arm.q)[0]
    out = tmp_path / "contact.html"
    view = View(robot, serve=False, record=out, record_fps=1000.0)  # a frame every tick
    for tick in range(30):
        loop.t = tick / 1000.0
        if tick == 10:
            loop.arm.contact_force = np.array([3.0, 0.0, 4.0])
        if tick == 20:  # the tool lifts off, and the table is forgotten
            loop.arm.contact_force = np.zeros(3)
            loop.arm.surface_shapes = {k: v for k, v in loop.arm.surface_shapes.items()
                                   if k != "table"}
        view.on_tick(loop)
    view.close()
    commands = commands_of(out)
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    placed = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands
              if c["type"] == "set_transform"}
    table, block, ball = (objects[f"/meshcat/surfaces/{n}/body"]["geometries"][0]
                          for n in ("table", "block", "ball"))
    assert (table["type"], table["width"], table["height"], table["depth"]) == (
        "BoxGeometry", 1.2, 1.2, 0.005)  # a slab 1.2 m square, 5 mm thick
    assert placed["/meshcat/surfaces/table/body"][2, 3] == pytest.approx(-0.0025)  # top: 0
    assert block["type"] == "BoxGeometry"
    assert [block["width"], block["height"], block["depth"]] == pytest.approx([0.2] * 3)
    assert (ball["type"], ball["radius"]) == ("SphereGeometry", pytest.approx(0.05))
    for name in ("table", "block", "ball"):
        material = objects[f"/meshcat/surfaces/{name}/body"]["materials"][0]
        assert (material["opacity"], material["transparent"]) == (1.0, False), name
        red, green = material["color"] >> 16, (material["color"] >> 8) & 0xFF
        assert red - green < 60, f"{name} looks like an obstacle: {material['color']:06x}"

    clips = {a["path"]: {t["name"]: [(k["time"], k["value"]) for k in t["keys"]]
                         for t in a["clip"]["tracks"]} for a in animation_of(out)}
    table_at = clips["/meshcat/surfaces/table"]
    assert table_at[".position"][0][1][2] == pytest.approx(0.3, abs=1e-6)  # on its plane
    assert [v for _, v in table_at[".visible"]] == [True, False, False]
    assert table_at[".visible"][1][0] == pytest.approx(0.020)  # gone when it went
    assert [v for _, v in clips["/meshcat/surfaces/ball"][".visible"]] == [True, True]
    block_turn = Rotation.from_quat(clips["/meshcat/surfaces/block"][".quaternion"][0][1])
    assert np.degrees(block_turn.as_rotvec()) == pytest.approx([0, 0, 30], abs=1e-3)
    contact = clips["/meshcat/contact"][".visible"]
    assert [v for _, v in contact] == [True, False, False]  # hidden when the force is 0
    assert contact[1][0] == pytest.approx(0.020)

    head_length = objects["/meshcat/contact/head"]["geometries"][0]["height"]
    head, shaft = clips["/meshcat/contact/head"], clips["/meshcat/contact/shaft"]
    for t, force in ((0.0, np.array([0.0, 0.0, 15.0])), (0.010, np.array([3.0, 0.0, 4.0]))):
        def at(track: list, t: float = t) -> np.ndarray:
            return np.array(next(v for when, v in track if when == pytest.approx(t)))

        along = force / np.linalg.norm(force)
        for part in (head, shaft):  # both point along the force
            y = Rotation.from_quat(at(part[".quaternion"])).as_matrix()[:, 1]
            assert y == pytest.approx(along, abs=1e-5)
        apex = at(head[".position"]) + along * head_length / 2
        assert apex - tool == pytest.approx(force * CONTACT_SCALE, abs=1e-5)  # 1 cm per N
        tail = at(shaft[".position"]) - along * at(shaft[".scale"])[1] / 2
        assert tail == pytest.approx(tool, abs=1e-5)  # it starts at the tool point


#: Each surface's solid as the page has it: its geometry's type and parameters, its material.
SURFACES_JS = """() => {
    const group = viewer.scene_tree.children["meshcat"].children["surfaces"];
    const out = {};
    for (const [name, node] of Object.entries(group ? group.children : {})) {
        const body = node.children["body"].object.children[0];
        out[name] = {type: body.geometry.type, ...body.geometry.parameters,
                     opacity: body.material.opacity, transparent: body.material.transparent};
    }
    return out;
}"""


def base_frame(elements: list[float]) -> np.ndarray:
    """A page's world matrix (three.js' column-major elements, y up) in the base frame (z up)."""
    to_base = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])
    return to_base @ np.array(elements).reshape(4, 4).T


def colours(png: bytes) -> tuple[float, int]:
    """The share of the canvas in the surfaces' sand colour; how many pixels are amber."""
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    sand = (r > 90) & (r - b > 30) & (r - g > 5) & (r - g < 45)
    amber = (r > 200) & (g > 110) & (g < 190) & (b < 90)
    return float(sand.mean()), int(amber.sum())


def test_the_live_view_shows_surfaces_and_the_contact_force_in_chromium(browser, robot) -> None:
    from cosmos.observers.view import CONTACT_SCALE

    loop = contact_loop(robot)
    tool = pose_of(robot, loop.arm.q)[0]
    with View(robot, serve=True, fps=1000.0) as view:  # a frame every tick
        view.on_tick(loop)
        page = browser.new_page(viewport={"width": 960, "height": 640})
        errors: list[str] = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(view.url)
        page.wait_for_function("() => typeof viewer !== 'undefined' && Object.keys(viewer"
                               ".scene_tree.children['meshcat']?.children['surfaces']?.children"
                               " ?? {}).length === 3", timeout=20_000)
        drawn(page)
        surfaces = page.evaluate(SURFACES_JS)
        assert surfaces["table"] == {"type": "BoxGeometry", "width": pytest.approx(1.2),
                                     "height": pytest.approx(1.2), "depth": pytest.approx(0.005),
                                     "widthSegments": 1, "heightSegments": 1,
                                     "depthSegments": 1, "opacity": 1, "transparent": False}
        assert surfaces["ball"]["type"] == "SphereGeometry"
        assert surfaces["ball"]["radius"] == pytest.approx(0.05)
        assert (surfaces["block"]["opacity"], surfaces["ball"]["opacity"]) == (1, 1)
        table = base_frame(page.evaluate(MATRIX_JS, "surfaces/table/body"))
        assert table[2, 3] + 0.0025 == pytest.approx(0.3, abs=1e-6)  # its top face on the plane
        assert page.evaluate(VISIBLE_JS, "contact")
        head = base_frame(page.evaluate(MATRIX_JS, "contact/head"))
        along = head[:3, 1] / np.linalg.norm(head[:3, 1])
        assert along == pytest.approx([0, 0, 1], abs=1e-6)
        apex = head[:3, 3] + along * 0.045 / 2
        assert apex - tool == pytest.approx([0, 0, 15 * CONTACT_SCALE], abs=1e-5)
        sand, amber = colours(canvas_png(page))
        assert sand > 0.05, f"the surfaces are not visible: {sand:.2%} of the canvas"
        assert amber > 50, f"the contact arrow is not visible: {amber} pixels"

        loop.arm.contact_force = np.zeros(3)  # the tool lifts off, the table is forgotten
        loop.arm.surface_shapes = {k: v for k, v in loop.arm.surface_shapes.items()
                                   if k != "table"}
        view.on_tick(loop)
        page.wait_for_function("() => viewer.scene_tree.children['meshcat'].children"
                               "['surfaces'].children['table'] === undefined", timeout=10_000)
        assert sorted(page.evaluate(SURFACES_JS)) == ["ball", "block"]
        assert not page.evaluate(VISIBLE_JS, "contact")
        drawn(page)
        assert colours(canvas_png(page))[1] < amber / 10  # the arrow went with the force
        assert not errors
        page.close()


def test_the_compiled_encoding_of_a_frame_is_meshcats_set_transform(robot) -> None:
    """Every pose of a frame, encoded by the compiled kernel, is byte for byte what Meshcat's
    ``umsgpack.packb(SetTransform(matrix, path).lower())`` is."""
    from meshcat.commands import SetTransform
    from meshcat.path import Path as MeshcatPath

    from cosmos.observers import view as module

    view = View(robot, serve=False)
    matrices = np.random.default_rng(3).normal(size=view._matrices.shape)
    heads, offsets = module._transform_heads(view._paths)
    out = np.empty(heads.size + 16 * 9 * len(view._paths), dtype=np.uint8)
    size = module._kernels()[2](matrices, heads, offsets, sys.byteorder == "little", out)
    records = module._records(out[:size].tobytes())
    assert size == out.size
    assert [path for _, path, _ in records] == view._paths
    for (kind, path, data), matrix in zip(records, matrices, strict=True):
        assert kind == b"t"
        assert data == umsgpack.packb(SetTransform(matrix, MeshcatPath().append(path)).lower())
        assert umsgpack.unpackb(data)["matrix"] == matrix.T.ravel().tolist()  # column by column
    from cosmos.control.shapes import obstacle_row

    ball = module._obstacle("/meshcat/obstacles/ball", obstacle_row("sphere", (0.1, -0.6, 1.3),
                                                                     radius=0.05))
    ball.move(matrices[0])  # a SHIFT moves an obstacle at every frame
    assert ball.record() == module._record(module._command(SetTransform(
        matrices[0], MeshcatPath().append("/meshcat/obstacles/ball"))))


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """The (address, port) of each TCP socket of process ``pid`` that listens."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table, width in (("tcp", 8), ("tcp6", 32)):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in inodes:  # 0A: LISTEN
                continue
            address, port = fields[1].split(":")
            raw = bytes.fromhex(address)
            # /proc writes each 32-bit word of the address in the host's byte order
            words = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            family = socket.AF_INET if width == 8 else socket.AF_INET6
            found.append((socket.inet_ntop(family, words), int(port, 16)))
    return found


def other_addresses() -> set[str]:
    """This machine's addresses that are not loopback."""
    found = set()
    try:
        for info in socket.getaddrinfo(socket.gethostname(), None):
            found.add(str(info[4][0]))
    except OSError:
        pass
    if shutil.which("ip"):
        listing = subprocess.run(["ip", "-o", "addr"], capture_output=True, text=True).stdout
        found |= set(re.findall(r"inet6? ([0-9a-fA-F.:]+)/", listing))
    return {a for a in found if not (a.startswith("127.") or a == "::1" or a.startswith("fe80"))}


def test_the_server_listens_on_loopback_only(robot) -> None:
    view = View(robot, serve=True)
    try:
        port = int(view.url.rsplit(":", 1)[1].split("/")[0])
        sockets = listening_sockets(view.server_pid)
        assert (("127.0.0.1", port)) in sockets
        assert len(sockets) == 1, sockets  # the web server: the view feeds it through a pipe
        assert all(address == "127.0.0.1" for address, _ in sockets), sockets
        for address in other_addresses():
            family = socket.AF_INET6 if ":" in address else socket.AF_INET
            with socket.socket(family, socket.SOCK_STREAM) as probe:
                probe.settimeout(2.0)
                with pytest.raises(OSError):
                    probe.connect((address, port))
    finally:
        view.close()
    assert view._server.process.returncode is not None


def test_host_option_widens_where_it_listens(robot) -> None:
    with View(robot, serve=True, host="0.0.0.0") as view:
        assert [address for address, _ in listening_sockets(view.server_pid)] == ["0.0.0.0"]


def test_an_address_beyond_this_machine_gets_a_warning_naming_what_is_exposed() -> None:
    url = "http://myhost:7003/static/"
    for host in ("127.0.0.1", "localhost", "::1", "127.0.0.2"):
        assert exposure_warning(host, url, starts_run=True) is None, host
    assert exposure_warning("0.0.0.0", url, starts_run=True) == (
        "cosmos: warning: the view listens on 0.0.0.0 port 7003 (every network interface): "
        "anyone who can reach this machine there can watch the arm and, by opening the page, "
        "start the run; --host 127.0.0.1 keeps it to this machine")
    assert exposure_warning("192.0.2.7", url, starts_run=False) == (
        "cosmos: warning: the view listens on 192.0.2.7 port 7003: anyone who can reach this "
        "machine there can watch the arm; --host 127.0.0.1 keeps it to this machine")
    assert "on :: port 7003 (every network interface)" in exposure_warning(
        "::", url, starts_run=False)


def test_run_and_repl_warn_when_the_view_listens_on_every_interface(tmp_path: Path) -> None:
    program = tmp_path / "short.cos"
    program.write_text('PRINT "ran"\n')
    run = cosmos("run", str(program), "--view", "--host", "0.0.0.0", "--view-wait", "0.2",
                 cwd=tmp_path)
    repl = cosmos("repl", "--view", "--host", "0.0.0.0", cwd=tmp_path, stdin=subprocess.PIPE)
    out, err = run.communicate(timeout=120)
    assert run.returncode == 0 and out == "ran\n"
    port = re.search(r"view: http://[^:]+:(\d+)/static/", err)[1]
    assert (f"cosmos: warning: the view listens on 0.0.0.0 port {port} (every network "
            "interface): anyone who can reach this machine there can watch the arm and, by "
            "opening the page, start the run") in err
    out, err = repl.communicate('PRINT "typed"\n', timeout=120)
    assert repl.returncode == 0 and out == "typed\n"
    port = re.search(r"view: http://[^:]+:(\d+)/static/", err)[1]
    assert (f"the view listens on 0.0.0.0 port {port} (every network interface): anyone who "
            "can reach this machine there can watch the arm;") in err


def test_a_port_in_use_is_a_clear_error_not_a_hang(robot, tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        start = time.monotonic()
        with pytest.raises(ViewError, match=f"cannot listen on 127.0.0.1 port {port}: in use"):
            View(robot, serve=True, port=port)
        assert time.monotonic() - start < 10.0
        run = cosmos("run", str(PROGRAMS / "avoid_cylinder.cos"), "--view", "--port", str(port),
                     cwd=tmp_path)
        _, stderr = run.communicate(timeout=60)
    assert run.returncode == 2
    assert f"cosmos: error: cannot listen on 127.0.0.1 port {port}: in use" in stderr
    assert "Traceback" not in stderr


def test_a_view_that_cannot_start_is_an_error(robot, tmp_path: Path) -> None:
    with pytest.raises(ViewError, match="cannot listen on 192.0.2.254"):  # not this machine's
        View(robot, serve=True, host="192.0.2.254")
    with pytest.raises(ViewError, match="port must be 1 to 65535"):
        View(robot, serve=True, port=70000)
    with pytest.raises(ViewError, match="cannot write"):
        View(robot, serve=False, record=tmp_path / "no" / "such" / "folder.html")
    from cosmos.observers.view import _Server

    with pytest.raises(ViewError, match="did not start within"):
        _Server("127.0.0.1", None, timeout=0.01)


def drawn(page) -> None:
    """Wait until the page has drawn what it was last told (two animation frames)."""
    page.evaluate("() => new Promise(done => requestAnimationFrame(() => "
                  "requestAnimationFrame(done)))")


def save_picture(path: Path) -> None:
    """The README's picture: avoid_cylinder.cos past the post, complying, pushed (at 2.8 s)."""
    import tempfile

    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as folder, sync_playwright() as playwright:
        out = recording(Path(folder))
        instance = playwright.chromium.launch(executable_path=chromium(), args=CHROMIUM_ARGS)
        try:
            page = open_page(instance, out.as_uri())
            page.evaluate("() => { viewer.animator.pause(); viewer.animator.seek(2.8); }")
            drawn(page)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(canvas_png(page))
        finally:
            instance.close()


if __name__ == "__main__":
    save_picture(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/images/view.png"))


# -- an arm of a URDF file: its own meshes ------------------------------------------------------


def test_the_panda_is_drawn_with_its_own_meshes_where_pinocchio_places_them(tmp_path) -> None:
    """Each geometry of the Panda's visual model (built here anew from the file, the fingers
    locked) is one mesh object holding its file's data, placed at Pinocchio's oMg (to 1e-9) at
    a configuration off HOME; no capsule is drawn."""
    import pinocchio as pin

    from cosmos.control import OperationalSpaceController, TaskMode
    from cosmos.robot import load
    from cosmos.robot.urdf import package_dirs

    panda = load("panda")
    full = pin.buildModelFromUrdf(panda.spec.path)
    visual = pin.buildGeomFromUrdf(full, panda.spec.path, pin.GeometryType.VISUAL,
                                   package_dirs=package_dirs())
    fingers = [full.getJointId(name) for name in ("panda_finger_joint1", "panda_finger_joint2")]
    reduced, (visual,) = pin.buildReducedModel(full, [visual], fingers, pin.neutral(full))
    q = panda.posture("home") + np.linspace(-0.4, 0.4, 7)
    data, placements = reduced.createData(), pin.GeometryData(visual)
    pin.forwardKinematics(reduced, data, q)
    pin.updateGeometryPlacements(reduced, data, visual, placements)

    out = tmp_path / "panda.html"
    view = View(panda, serve=False, record=out, record_fps=1000.0)
    loop = SimpleNamespace(controller=OperationalSpaceController(panda),
                           arm=SimpleNamespace(q=q, force=np.zeros(3)), mode=TaskMode.POSE,
                           rate=1000.0, t=0.0)
    for _ in range(3):
        view.on_tick(loop)
    for obj, oMg in zip(visual.geometryObjects, placements.oMg, strict=True):
        path = f"/meshcat/arm/{obj.name}"
        matrix = view._matrices[view._paths.index(path)]
        assert np.abs(matrix - oMg.homogeneous).max() < 1e-9
    view.close()
    objects = {c["path"]: c["object"] for c in commands_of(out) if c["type"] == "set_object"}
    meshes = [p for p in objects if p.startswith("/meshcat/arm/") and "tool_frame" not in p]
    assert sorted(meshes) == sorted(f"/meshcat/arm/{o.name}" for o in visual.geometryObjects)
    assert len(meshes) == 11  # 8 links, the hand and the two fingers
    for obj in visual.geometryObjects:
        geometry = objects[f"/meshcat/arm/{obj.name}"]["geometries"][0]
        assert geometry["type"] == "_meshfile" and geometry["format"] == "dae"
        assert geometry["data"] == Path(obj.meshPath).read_text()


def test_a_recording_of_the_panda_shows_its_meshes_where_pinocchio_places_them_in_chromium(
        browser, tmp_path: Path) -> None:
    """`cosmos run --robot panda --record` (the real command line), replayed in chromium: the
    page loads each of the 11 meshes (links, hand, fingers) without an error, and at the
    recording's end each stands where Pinocchio places that geometry at the trace's last
    angles (to 1e-5, the page's float32), and the canvas shows the arm."""
    import pinocchio as pin

    from cosmos.observers.trace import read_trace
    from cosmos.robot import load
    from cosmos.robot.urdf import visual_geometry

    program = tmp_path / "p.cos"
    program.write_text("MOVE JOINTS (20, -20, 10, -130, 10, 100, 30) DEG IN 1 S\n")
    out, trace = tmp_path / "panda.html", tmp_path / "panda.csv"
    run = subprocess.run([sys.executable, "-m", "cosmos", "run", str(program), "--robot",
                          "panda", "--record", str(out), "--trace", str(trace)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    panda = load("panda")
    columns = read_trace(trace)
    q = np.array([columns[f"q{i + 1}"][-1] for i in range(7)])
    visual = visual_geometry(panda.spec)
    data, placements = panda.model.createData(), pin.GeometryData(visual)
    pin.forwardKinematics(panda.model, data, q)
    pin.updateGeometryPlacements(panda.model, data, visual, placements)

    page = browser.new_page(viewport={"width": 960, "height": 640})
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(out.as_uri())
    names = [obj.name for obj in visual.geometryObjects]
    page.wait_for_function(  # (meshcat parses each mesh file's data as it is set)
        "(names) => typeof viewer !== 'undefined' && names.every(name => viewer.scene_tree"
        ".children['meshcat']?.children['arm']?.children[name]?.object.children.length > 0)",
        arg=names, timeout=60_000)
    duration = page.evaluate("() => { viewer.animator.pause(); return viewer.animator.duration; }")
    page.evaluate("(t) => viewer.animator.seek(t)", duration)
    drawn(page)
    assert len(names) == 11
    for name, oMg in zip(names, placements.oMg, strict=True):
        shown = base_frame(page.evaluate(MATRIX_JS, f"arm/{name}"))
        assert np.abs(shown - oMg.homogeneous).max() < 1e-5, name
    png = canvas_png(page)
    (tmp_path / "panda.png").write_bytes(png)
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    light = (abs(r - g) < 20) & (abs(g - b) < 30) & (r > 150)  # the Panda's white, lit
    assert light.mean() > 0.01, f"the arm is not visible: {light.mean():.2%} light pixels"
    assert not errors
    page.close()
