"""Tests of fjr_pin.viz.playback: the exported HTML (static checks and a headless browser) and
the live meshcat viewer.

The browser tests render the exported file in headless Chromium (tests/browser.py) with
the network cut off, and check what a person would: the robot is drawn (the picture
differs from the same page with the robot hidden), the animation moves (two times of a
motion give different pictures), and the clip's time axis is right (two times at which
the motion passes through the same configuration give the same picture).
"""

from __future__ import annotations

import json
import os
import re

import browser as br  # tests/browser.py (pytest puts tests/ on sys.path)
import numpy as np
import pytest
from helpers import process_gone

import fjr_pin
from fjr_pin.errors import ParameterError
from fjr_pin.viz import playback
from fjr_pin.viz.playback import ForceArrow, LiveViewer, embed_html, export_html


@pytest.fixture(scope="module")
def planar():
    return fjr_pin.RobotArm.from_name("planar_2r")


@pytest.fixture(scope="module")
def panda():
    return fjr_pin.RobotArm.from_name("panda")


def swing(arm, duration=2.0, n=201, amplitude=0.8):
    """q(t) = q0 + A sin(pi t / T) on every joint: q(t) = q(T - t), extreme at T/2."""
    t = np.linspace(0.0, duration, n)
    q = arm.neutral()[None, :] + amplitude * np.sin(np.pi * t / duration)[:, None]
    return t, q


# ---------------------------------------------------------------------- static checks
def test_html_is_self_contained(planar, tmp_path):
    t, q = swing(planar)
    path = export_html(planar, t, q, tmp_path / "run.html")
    text = path.read_text(encoding="utf-8")
    assert path.is_absolute() and text.startswith("<!DOCTYPE html>")
    # No resource is fetched from anywhere: no src/href attribute, no CSS import.
    assert not re.search(r"<(script|img|link|iframe)[^>]+(src|href)\s*=", text, re.I)
    assert "@import" not in text
    assert not re.search(r"""(src|href)\s*=\s*["']?https?:""", text, re.I)
    # meshcat's viewer is inlined (its class is defined in the file itself).
    assert "MeshCat" in text and len(text) > 500_000


def test_page_info_matches_the_motion(planar, tmp_path):
    t, q = swing(planar, duration=1.5)
    path = export_html(planar, t + 2.0, q, tmp_path / "run.html", fps=20)
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="fjr-info">(.*?)</script>', text, re.S)
    info = json.loads(m.group(1))
    assert info["t0"] == pytest.approx(2.0)
    assert info["duration"] == pytest.approx(1.5)
    assert info["frames"] == 1.5 * 20 + 1
    assert info["animated"] is True


def test_frame_times_cover_the_motion():
    t = np.array([0.0, 0.25, 1.01])
    times = playback._frame_times(t, 10.0)
    assert times[0] == 0.0 and times[-1] == pytest.approx(1.01)
    np.testing.assert_allclose(np.diff(times[:-1]), 0.1)


def test_arrow_pose_geometry():
    """The tip sits at the point, +y maps to the force direction, length = |F| * scale."""
    arrow = playback._Arrow("a", 0, np.zeros(3), np.zeros((1, 3)), 0, 0.005)
    head = playback._arrow_geometry(arrow)[0]
    tip = np.array([0.1, 0.2, 0.3])
    force = np.array([3.0, -4.0, 12.0])  # |F| = 13 N
    tip_out, quat, s, direction, shaft_len, shaft_y = playback._arrow_pose(
        arrow, tip, force, 0.01, np.array([0.0, 0.0, 1.0])
    )
    root, shaft = playback._arrow_matrices(tip_out, quat, s, shaft_y, shaft_len)
    np.testing.assert_allclose(root[:3, 3], tip)
    np.testing.assert_allclose(root[:3, :3] @ [0.0, 1.0, 0.0], force / 13.0, atol=1e-12)
    # The tail of the shaft (local y = shaft_y) is |F| * scale = 0.13 m behind the tip.
    tail = root @ [0.0, shaft_y, 0.0, 1.0]
    np.testing.assert_allclose(np.linalg.norm(tail[:3] - tip), 0.13, rtol=1e-12)
    assert shaft_len == pytest.approx(0.13 - head)
    # Zero force: hidden (tiny scale), keeps the last direction.
    _, quat0, s0, dir0, _, _ = playback._arrow_pose(arrow, tip, np.zeros(3), 0.01, direction)
    assert s0 < 1e-5
    np.testing.assert_allclose(dir0, direction)
    np.testing.assert_allclose(quat0, quat)


def test_auto_camera_sees_the_whole_box():
    """Every corner of the framed box projects inside the 4:3 view with its margin."""
    lo, hi = np.array([-0.2, -0.3, 0.0]), np.array([0.4, 0.3, 1.1])
    view = playback._auto_camera(lo, hi)
    w = np.subtract(view.position, view.target)
    w /= np.linalg.norm(w)
    right = np.cross([0, 0, 1.0], w)
    right /= np.linalg.norm(right)
    up = np.cross(w, right)
    tan_v = np.tan(np.deg2rad(playback._VIEW_FOV_DEG) / 2)
    for c in np.array(np.meshgrid(*zip(lo, hi, strict=True))).reshape(3, -1).T:
        rel = c - view.position
        depth = -rel @ w
        assert depth > 0
        assert abs(rel @ up) / depth <= tan_v
        assert abs(rel @ right) / depth <= tan_v * playback._VIEW_ASPECT


def test_atomic_write_keeps_old_file_on_error(planar, tmp_path, monkeypatch):
    target = tmp_path / "run.html"
    target.write_text("previous export", encoding="utf-8")
    t, q = swing(planar)

    def broken(commands):
        raise RuntimeError("interrupted mid-export")

    # _payload runs after the page head and meshcat's script are already on disk.
    monkeypatch.setattr(playback, "_payload", broken)
    with pytest.raises(RuntimeError, match="interrupted"):
        export_html(planar, t, q, target)
    assert target.read_text(encoding="utf-8") == "previous export"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.html"]  # no temporary left


def test_export_replaces_file_with_normal_mode(planar, tmp_path):
    target = tmp_path / "sub" / "run.html"
    t, q = swing(planar)
    export_html(planar, t, q, target)
    first = target.stat().st_size
    export_html(planar, t[:1], q[:1], target)  # a still scene replaces the clip
    assert target.stat().st_size != first
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    assert [p.name for p in target.parent.iterdir()] == ["run.html"]


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(q=np.zeros((5, 2))), r"expected shape \(201, 2\)"),
        (dict(q=np.zeros((2, 201))), r"transposed"),
        (dict(t=np.r_[0.0, 0.5, 0.5, np.linspace(1, 2, 198)]), "strictly increasing"),
        (dict(t=np.linspace(2, 0, 201)), "strictly increasing"),
        (dict(fps=0), "fps"),
        (
            dict(
                forces=[
                    dict(name="f", link="no_such_link", point=(0, 0, 0), force=np.zeros((201, 3)))
                ]
            ),
            "unknown link 'no_such_link'",
        ),
        (
            dict(forces=[dict(name="f", link="link2", point=(0, 0), force=np.zeros((201, 3)))]),
            "point",
        ),
        (
            dict(forces=[dict(name="f", link="link2", point=(0, 0, 0), force=np.zeros((200, 3)))]),
            r"force \[N\]: expected shape \(201, 3\)",
        ),
        (
            dict(
                forces=[
                    dict(
                        name="f",
                        link="link2",
                        point=(0, 0, 0),
                        force=np.zeros((201, 3)),
                        color="pink",
                    )
                ]
            ),
            "colour",
        ),
        (dict(camera=((1, 1, 1), (1, 1, 1))), "coincide"),
    ],
)
def test_bad_input_raises_parameter_error(planar, tmp_path, change, match):
    t, q = swing(planar)
    kwargs = dict(t=t, q=q)
    kwargs.update(change)
    t_, q_ = kwargs.pop("t"), kwargs.pop("q")
    out = tmp_path / "bad.html"
    with pytest.raises(ParameterError, match=match):
        export_html(planar, t_, q_, out, **kwargs)
    assert not out.exists()


def test_unknown_link_message_lists_links(planar, tmp_path):
    t, q = swing(planar)
    arrow = ForceArrow("applied", "hand", (0, 0, 0), np.zeros((t.size, 3)))
    with pytest.raises(ParameterError) as err:
        export_html(planar, t, q, tmp_path / "x.html", forces=[arrow])
    assert "link2" in str(err.value) and "'hand'" in str(err.value)


def test_embed_html_uses_srcdoc(planar, tmp_path):
    import IPython  # noqa: F401  (installed with the test extra via ipykernel)

    t, q = swing(planar)
    path = export_html(planar, t, q, tmp_path / "run.html")
    shown = embed_html(path, height=300)
    assert "<iframe srcdoc=" in shown.data and "height: 300px" in shown.data
    assert '"' not in shown.data.split('srcdoc="', 1)[1].split('" style=', 1)[0]


# ---------------------------------------------------------------------- browser
#: Height of the page's controls bar (button, slider, key help) at 800 px wide, and more [px].
CONTROLS = 80


def shoot(path, tmp_path, fragment, name):
    return br.screenshot(br.file_url(path, fragment), tmp_path / f"{name}.png").astype(int)


def changed(a, b, threshold=40):
    """Fraction of pixels whose colour differs by more than ``threshold`` (sum over RGB)."""
    return float(np.mean(np.abs(a - b).sum(axis=2) > threshold))


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.parametrize("robot", ["planar_2r", "panda"])
def test_browser_draws_and_animates(robot, tmp_path):
    """The robot is drawn, centred and large; the clip moves and its time axis is right."""
    br.browser_or_skip()
    arm = fjr_pin.RobotArm.from_name(robot)
    t, q = swing(arm, duration=2.0, n=401)
    t = t + 1.0  # a time axis that does not start at zero
    path = export_html(arm, t, q, tmp_path / f"{robot}.html", fps=25)
    # The same page with the robot hidden: the background, grid and axes only.
    bare = tmp_path / "bare.html"
    hide = (
        "<script>var fjrHide = setInterval(function () {"
        ' if (document.body.getAttribute("data-fjr-ready") !== "1") return;'
        ' viewer.scene_tree.find(["meshcat", "robot"]).set_property("visible", false);'
        " viewer.set_dirty(); clearInterval(fjrHide); }, 10);</script></body>"
    )
    bare.write_text(path.read_text(encoding="utf-8").replace("</body>", hide), encoding="utf-8")

    # t = 1.4 s and 2.6 s are mirror times of the swing (same q), at frame boundaries.
    a = shoot(path, tmp_path, "t=1.4", "a")
    a_again = shoot(path, tmp_path, "t=2.6", "a_again")
    b = shoot(path, tmp_path, "t=2.0", "b")  # the extreme of the swing
    empty = shoot(bare, tmp_path, "t=1.4", "empty")

    h, w = a.shape[:2]
    body = slice(60, h - CONTROLS), slice(0, w)  # between the overlay and the controls bar
    robot_px = np.abs(a - empty).sum(axis=2) > 40
    # The robot covers a good part of the picture and lies around its centre.
    assert robot_px[body].mean() > 0.01, "robot not drawn"
    ys, xs = np.nonzero(robot_px[body])
    ys = ys + 60
    assert 0.2 * w < xs.mean() < 0.8 * w and 0.2 * h < ys.mean() < 0.8 * h
    assert (xs.max() - xs.min()) > 0.15 * w or (ys.max() - ys.min()) > 0.3 * h, "robot tiny"
    # Moving: the extreme pose differs from the pose at 1.4 s.
    assert changed(a[body], b[body]) > 0.005, "animation did not move"
    # Same configuration at the mirror time: the same picture (clock text excepted).
    assert changed(a[body], a_again[body]) < 0.1 * changed(a[body], b[body])


@pytest.mark.browser
@pytest.mark.slow
def test_browser_draws_force_arrows(planar, tmp_path):
    """An arrow appears while the force is on and is gone when it is zero."""
    br.browser_or_skip()
    t, q = swing(planar, duration=2.0, n=401, amplitude=0.0)  # robot at rest
    force = np.zeros((t.size, 3))
    on = (t > 0.5) & (t < 1.5)
    force[on] = [0.0, 0.0, -30.0]
    arrow = ForceArrow("applied", "link2", (0.3, 0.0, 0.0), force, color="#d62828")
    path = export_html(planar, t, q, tmp_path / "f.html", forces=[arrow])
    off = shoot(path, tmp_path, "t=0.2", "off")
    with_arrow = shoot(path, tmp_path, "t=1.0", "on")
    off_again = shoot(path, tmp_path, "t=1.8", "off_again")
    body = slice(110, -CONTROLS), slice(None)  # below the overlay, above the controls bar
    red = (with_arrow[..., 0] > 150) & (with_arrow[..., 1] < 90) & (with_arrow[..., 2] < 90)
    red_off = (off[..., 0] > 150) & (off[..., 1] < 90) & (off[..., 2] < 90)
    assert red[body].sum() > red_off[body].sum() + 300, "arrow not drawn"
    assert changed(off[body], off_again[body]) < 0.001


def _magenta_columns(img, x0: int) -> np.ndarray:
    """Columns (>= x0) holding the plot cursor's magenta (#e6007e)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    mask = (r > 180) & (g < 80) & (b > 80) & (b < 180)
    mask[:, :x0] = False
    return np.nonzero(mask.sum(axis=0) >= 15)[0]


@pytest.mark.browser
@pytest.mark.slow
def test_browser_slider_moves_the_robot_and_the_plot_cursor(planar, tmp_path):
    """The time slider (driven here by the #t= link, which sets the slider's value and
    fires its input event, as a drag does) moves the robot and the plot's cursor to
    that time; a click on the plot seeks there."""
    br.browser_or_skip()
    t, q = swing(planar, duration=2.0, n=401)
    panel = {"title": "joint 1", "unit": "rad", "series": [{"label": "q1", "y": q[:, 0]}]}
    path = export_html(planar, t, q, tmp_path / "p.html", fps=25, plots=[panel])
    size = (1200, 700)
    a = br.screenshot(br.file_url(path, "t=0.4"), tmp_path / "a.png", size=size).astype(int)
    b = br.screenshot(br.file_url(path, "t=1.0"), tmp_path / "b.png", size=size).astype(int)
    w = size[0]
    scene = slice(60, size[1] - CONTROLS), slice(0, w - playback._PANEL_PX)
    assert changed(a[scene], b[scene]) > 0.005, "the robot did not move with the slider"
    xa, xb = (
        _magenta_columns(a, w - playback._PANEL_PX),
        _magenta_columns(b, w - playback._PANEL_PX),
    )
    assert xa.size and xb.size, "no time cursor in the plot panel"
    # the plot's time axis spans 0..2 s over the SVG's inner width (viewBox 380 wide,
    # margins 50 + 8, drawn 400 - 16 px wide): 0.6 s is 0.3 of that
    px = 0.3 * (380 - 58) * (playback._PANEL_PX - 16) / 380
    assert abs((xb.mean() - xa.mean()) - px) < 6, (xa, xb, px)
    # a click on the plot at t = 1.6 s moves the cursor (and the robot) there
    click = (
        "<script>var fjrClick = setInterval(function () {"
        ' if (document.body.getAttribute("data-fjr-ready") !== "1") return;'
        ' var svg = document.querySelector("#fjr-plots svg"), r = svg.getBoundingClientRect();'
        " var x = r.left + (50 + 0.8 * (380 - 58)) * r.width / 380;"
        ' svg.dispatchEvent(new MouseEvent("click", {clientX: x, clientY: r.top + 20}));'
        " clearInterval(fjrClick); }, 10);</script></body>"
    )
    clicked = tmp_path / "clicked.html"
    clicked.write_text(path.read_text(encoding="utf-8").replace("</body>", click), "utf-8")
    c = br.screenshot(br.file_url(clicked, "t=0.4"), tmp_path / "c.png", size=size).astype(int)
    d = br.screenshot(br.file_url(path, "t=1.6"), tmp_path / "d.png", size=size).astype(int)
    xc, xd = (
        _magenta_columns(c, w - playback._PANEL_PX),
        _magenta_columns(d, w - playback._PANEL_PX),
    )
    assert abs(xc.mean() - xd.mean()) < 3
    assert changed(c[scene], d[scene]) < 0.002, "the click did not seek the scene"


def test_page_states_its_controls(planar, tmp_path):
    """Play/pause button, time slider, the keys and the #t= link are on the page."""
    t, q = swing(planar)
    text = export_html(planar, t, q, tmp_path / "run.html").read_text(encoding="utf-8")
    for needle in ('id="fjr-play"', 'id="fjr-slider"', "<kbd>Space</kbd>", "#t=1.25"):
        assert needle in text, needle
    assert 'id="fjr-plots"' not in text  # no plots asked, no panel


# ---------------------------------------------------------------------- live viewer
@pytest.mark.slow
def test_live_viewer_starts_and_stops(planar):
    with LiveViewer(planar) as viewer:
        assert viewer.running
        assert viewer.url.startswith("http://127.0.0.1:")
        pid = viewer.server_pid
        viewer.display(np.array([0.3, -0.2]))
        t, q = swing(planar, duration=0.2, n=21)
        viewer.play(t, q, speed=4.0)
        with pytest.raises(ParameterError):
            viewer.display(np.zeros(3))
    assert not viewer.running
    # The process is gone: signalling it fails (or it is a zombie for its reaper).
    if not process_gone(pid, 10):
        pytest.fail(f"meshcat server {pid} still alive after close()")
    viewer.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        viewer.display(np.zeros(2))


@pytest.mark.slow
def test_two_live_viewers_get_different_ports(planar):
    with LiveViewer(planar) as v1, LiveViewer(planar) as v2:
        assert v1.url != v2.url and v1.zmq_url != v2.zmq_url
