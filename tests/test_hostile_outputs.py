"""Issue 24, section 2: hostile outputs and what reaches the terminal.

- a set of outputs is committed all or nothing: a destination that cannot be replaced (an
  immutable file, another user's file in a sticky directory) is refused before the first rename,
  and a rename that still fails (or Ctrl-C during the renames) puts the previous files back;
- outputs that are not plain files: a symbolic link is written through (its target replaced, the
  link kept), a FIFO or a character device is written through without being replaced, a block
  device or a socket is refused;
- two commands writing the same outputs at once leave the whole set of one of them (a lock);
- a non-UTF-8 file name neither crashes ``--images`` nor makes a result file unreadable;
- Ctrl-C always reads as an interrupt (exit 130, previous outputs intact), numba kernels too;
- control characters from names read from files (ESC, BEL, CR, newlines) never reach the
  terminal raw, and an error stays one line.

Each case: the exit code, one line naming the file or field, nothing written, previous outputs
intact.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import seeded

from handeye import se3, simulate
from handeye.cli import main
from handeye.errors import InputFileError
from handeye.io import atomic
from handeye.io.atomic import Outputs

SRC = Path(__file__).resolve().parents[1] / "src"
ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
ENV = {**os.environ, "PYTHONPATH": str(SRC)}


def _write_stations(d: Path, n: int, seed: int, robot_name: str = "robot.csv") -> tuple[Path, Path]:
    rng = seeded(seed)
    st = simulate.add_noise(rng, simulate.stations(rng, n), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)
    paths = []
    for name, T in ((robot_name, st.base_T_gripper), ("sensor.csv", st.cam_T_target)):
        rows = np.column_stack([T[:, :3, 3], se3.quat_from_matrix(T[:, :3, :3])])
        p = Path(d) / name               # a non-UTF-8 name is held with surrogate escapes
        with open(p, "w") as f:
            np.savetxt(f, rows, delimiter=",", header="x,y,z,qx,qy,qz,qw", comments="", fmt="%.12g")
        paths.append(p)
    return paths[0], paths[1]


@pytest.fixture
def files(tmp_path):
    _write_stations(tmp_path, 9, 2401)
    return tmp_path


def _calibrate(d, *extra):
    return main(["calibrate", "--robot", str(d / "robot.csv"), "--sensor", str(d / "sensor.csv"),
                 "--setup", "eye-in-hand", "-q", *extra])


def _hidden(d):
    return sorted(p.name for p in Path(d).iterdir() if p.name.startswith("."))


def _one_line(err: str) -> str:
    assert err.count("\n") == 1 and err.endswith("\n"), repr(err)
    return err


# ---- 1. all or nothing ----------------------------------------------------------------------------

def _chattr(flag: str, path) -> bool:
    try:
        return subprocess.run(["chattr", flag, str(path)], capture_output=True).returncode == 0
    except OSError:
        return False


@pytest.mark.skipif(not ROOT, reason="chattr +i needs root")
@pytest.mark.parametrize("precheck", [True, False])
def test_immutable_report_keeps_the_previous_result(files, capsys, monkeypatch, precheck):
    """An immutable existing report: refused before the first rename; with that check switched
    off, the rename over it fails and the result already renamed is put back."""
    if not precheck:
        monkeypatch.setattr(atomic._Target, "check_replaceable", lambda self: None)
    out, rep = files / "out.yaml", files / "r.html"
    out.write_text("old result\n")
    rep.write_text("old report\n")
    inode = os.stat(out).st_ino
    if not _chattr("+i", rep):
        pytest.skip("this file system does not take chattr +i")
    try:
        assert _calibrate(files, "-o", str(out), "--report", str(rep), "--export", str(files / "x.urdf")) == 1
    finally:
        _chattr("-i", rep)
    err = _one_line(capsys.readouterr().err)
    assert str(rep) in err and ("immutable" if precheck else "Operation not permitted") in err, err
    assert out.read_text() == "old result\n" and os.stat(out).st_ino == inode
    assert rep.read_text() == "old report\n" and not (files / "x.urdf").exists() and _hidden(files) == []


def _as_nobody(fn) -> str:
    """``fn()`` in a forked child running as ``nobody`` (uid 65534); what it returns, or its error."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                         # pragma: no cover - the child
        try:
            os.close(r)
            os.setgid(65534)
            os.setuid(65534)
            msg = fn()
        except BaseException as e:       # noqa: BLE001 - reported to the parent
            msg = f"{type(e).__name__}: {e}"
        os.write(w, msg.encode("utf-8", "backslashreplace"))
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        got = f.read().decode()
    os.waitpid(pid, 0)
    return got


@pytest.mark.skipif(not ROOT, reason="runs the writer as another user")
def test_another_users_file_in_a_sticky_directory():
    """As ``nobody`` in a sticky directory (``/tmp``): ``theirs.html`` (root's) cannot be
    replaced, which is refused before the first rename."""
    import shutil
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="handeye-sticky-", dir="/tmp"))

    def commit() -> str:
        out = Outputs()
        out.add(d / "mine.yaml", "new result\n")
        out.add(d / "theirs.html", "new report\n")
        try:
            out.commit()
        except InputFileError as e:
            return str(e)
        return "committed"

    try:
        os.chmod(d, 0o1777)
        (d / "theirs.html").write_text("old report\n")
        os.chmod(d / "theirs.html", 0o666)
        (d / "mine.yaml").write_text("old result\n")
        os.chown(d / "mine.yaml", 65534, 65534)
        err = _as_nobody(commit)
        assert err.startswith(f"{d}/theirs.html: ") and ".tmp" not in err and ".old" not in err, err
        assert "\n" not in err
        assert "another user" in err and "sticky" in err, err
        assert (d / "mine.yaml").read_text() == "old result\n"
        assert (d / "theirs.html").read_text() == "old report\n"
        assert _hidden(d) == []
    finally:
        shutil.rmtree(d)


def test_a_late_rename_failure_restores_every_previous_file(tmp_path, monkeypatch):
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.html", tmp_path / "c.urdf"
    a.write_text("old a\n")
    os.chmod(a, 0o600)
    inode = os.stat(a).st_ino
    real = os.replace

    def replace(src, dst):
        if str(dst) == str(c):
            raise OSError(1, "Operation not permitted")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    out = Outputs()
    for p in (a, b, c):
        out.add(p, f"new {p.name}\n")
    with pytest.raises(InputFileError) as e:
        out.commit()
    assert str(e.value) == f"{c}: cannot write: Operation not permitted"
    assert a.read_text() == "old a\n" and os.stat(a).st_ino == inode and stat.S_IMODE(os.stat(a).st_mode) == 0o600
    assert not b.exists() and not c.exists() and _hidden(tmp_path) == []


def test_ctrl_c_during_the_renames_restores_every_previous_file(tmp_path, monkeypatch):
    a, b = tmp_path / "a.yaml", tmp_path / "b.html"
    a.write_text("old a\n")
    b.write_text("old b\n")
    real, calls = os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    out = Outputs()
    out.add(a, "new a\n")
    out.add(b, "new b\n")
    with pytest.raises(KeyboardInterrupt):
        out.commit()
    assert a.read_text() == "old a\n" and b.read_text() == "old b\n" and _hidden(tmp_path) == []


def test_sigint_during_the_renames_restores_every_previous_file(tmp_path, monkeypatch):
    """A real SIGINT arriving between two renames: held until the renames are done (none is
    half recorded), then every previous file is put back and the interrupt raised."""
    a, b = tmp_path / "a.yaml", tmp_path / "b.html"
    a.write_text("old a\n")
    real, calls = os.replace, []

    def replace(src, dst):
        real(src, dst)
        calls.append(dst)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)

    monkeypatch.setattr(os, "replace", replace)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        out = Outputs()
        out.add(a, "new a\n")
        out.add(b, "new b\n")
        with pytest.raises(KeyboardInterrupt):
            out.commit()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(calls) >= 2                      # the second rename ran: the interrupt was held
    assert a.read_text() == "old a\n" and not b.exists() and _hidden(tmp_path) == []


# ---- 2. outputs that are not plain files --------------------------------------------------------

def test_symlinked_outputs_are_written_through(files, capsys):
    real = files / "real"
    real.mkdir()
    (real / "result.yaml").write_text("old\n")
    os.chmod(real / "result.yaml", 0o640)
    (files / "out.yaml").symlink_to(real / "result.yaml")
    (files / "r.html").symlink_to(real / "report.html")          # dangling: its target is created
    assert _calibrate(files, "-o", str(files / "out.yaml"), "--report", str(files / "r.html")) == 0
    assert os.path.islink(files / "out.yaml") and os.path.islink(files / "r.html")
    assert "handeye calibration result" in (real / "result.yaml").read_text()
    assert stat.S_IMODE(os.stat(real / "result.yaml").st_mode) == 0o640
    assert (real / "report.html").read_text().lstrip().lower().startswith("<!doctype html")
    assert _hidden(files) == [] and _hidden(real) == []


def test_a_link_to_an_input_is_refused(files, capsys):
    (files / "out.yaml").symlink_to(files / "robot.csv")
    before = (files / "robot.csv").read_text()
    assert _calibrate(files, "-o", str(files / "out.yaml")) == 1
    err = _one_line(capsys.readouterr().err)
    assert "refusing to overwrite an input file" in err and str(files / "out.yaml") in err
    assert (files / "robot.csv").read_text() == before


def test_fifo_is_written_through_not_replaced(files, capsys):
    fifo = files / "report.fifo"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    assert _calibrate(files, "-o", str(files / "out.yaml"), "--report", str(fifo)) == 0
    reader.join(30)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert got and got[0].lstrip().lower().startswith(b"<!doctype html")
    assert (files / "out.yaml").exists() and _hidden(files) == []


@pytest.mark.skipif(not ROOT, reason="mknod needs root")
def test_character_device_is_written_through_not_replaced(files, capsys):
    """A private copy of /dev/null (char 1:3): ``--report`` to it leaves the device node."""
    null = files / "null"
    os.mknod(null, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    assert _calibrate(files, "-o", str(files / "out.yaml"), "--report", str(null)) == 0
    st = os.lstat(null)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == os.makedev(1, 3)
    assert (files / "out.yaml").exists()


_STDOUT_CHILD = """
import sys
from handeye.io.atomic import Outputs
print("before", flush=True)
out = Outputs()
out.add(sys.argv[1], "the report\\n")
out.commit()
print("after", flush=True)
"""


@pytest.mark.parametrize("name", ["/dev/stdout", "/dev/fd/1", "/proc/self/fd/1"])
@pytest.mark.parametrize("to_file", [False, True])
def test_dev_stdout_writes_to_the_commands_own_output(tmp_path, name, to_file):
    """``--report /dev/stdout``: to a pipe, and to a redirected file (appended where the command's
    output stands, the file not replaced)."""
    if not os.path.exists(name):
        pytest.skip(f"no {name}")
    if to_file:
        target = tmp_path / "stdout.txt"
        with open(target, "w") as f:
            inode = os.fstat(f.fileno()).st_ino
            subprocess.run([sys.executable, "-c", _STDOUT_CHILD, name], env=ENV, stdout=f, check=True, timeout=60)
        assert target.read_text() == "before\nthe report\nafter\n" and os.stat(target).st_ino == inode
    else:
        res = subprocess.run([sys.executable, "-c", _STDOUT_CHILD, name], env=ENV, capture_output=True, text=True,
                             check=True, timeout=60)
        assert res.stdout == "before\nthe report\nafter\n"


def test_socket_output_is_refused(files, capsys):
    sock_path = files / "s.sock"
    s = socket.socket(socket.AF_UNIX)
    try:
        s.bind(str(sock_path))
        assert _calibrate(files, "-o", str(files / "out.yaml"), "--report", str(sock_path)) == 1
    finally:
        s.close()
    err = _one_line(capsys.readouterr().err)
    assert str(sock_path) in err and "is a socket" in err, err
    assert not (files / "out.yaml").exists() and _hidden(files) == []


@pytest.mark.skipif(not ROOT, reason="mknod needs root")
def test_block_device_output_is_refused(files, capsys):
    dev = files / "disk"
    os.mknod(dev, stat.S_IFBLK | 0o600, os.makedev(7, 250))     # a loop device number, never opened
    (files / "out.yaml").write_text("old\n")
    assert _calibrate(files, "-o", str(files / "out.yaml"), "--export", str(dev) + ".urdf", "--report", str(dev)) == 1
    err = _one_line(capsys.readouterr().err)
    assert str(dev) in err and "block device" in err, err
    assert stat.S_ISBLK(os.lstat(dev).st_mode) and (files / "out.yaml").read_text() == "old\n"
    assert not (files / "disk.urdf").exists()


# ---- 3. two commands writing the same outputs ---------------------------------------------------

N_FILES, ROUNDS = 4, 12


def _racer(d: str, tag: str, start, done, slow: bool, lock: bool, step=None):
    if slow:                # a pause after each rename: a mixed set would be all but certain
        real = os.replace

        def replace(src, dst):
            real(src, dst)
            if step is not None:        # without the lock: the two commits rename in lockstep
                step.wait(timeout=60)
            else:
                time.sleep(0.002)

        os.replace = replace
    if not lock:
        atomic._Locks.__enter__ = lambda self: self
    for r in range(ROUNDS):
        start.wait()
        out = Outputs()
        for k in range(N_FILES):
            out.add(os.path.join(d, f"f{k}.txt"), f"{tag} {r}\n")
        out.commit()
        done.wait()


def _race(d: Path, *, lock: bool) -> int:
    """Two processes commit the same N_FILES files ROUNDS times, released together; the number of
    rounds that ended with files from both."""
    ctx = multiprocessing.get_context("fork")
    start, done = ctx.Barrier(3), ctx.Barrier(3)
    # with the lock, a pause after each rename gives the other commit every chance to interleave;
    # without it, a barrier after each rename interleaves them file by file (a round stays unmixed
    # with probability 1/8, all 12 with 1e-11), whatever the machine's load
    step = None if lock else ctx.Barrier(2)
    procs = [ctx.Process(target=_racer, args=(str(d), tag, start, done, True, lock, step)) for tag in "AB"]
    for p in procs:
        p.start()
    mixed = 0
    try:
        for _ in range(ROUNDS):
            start.wait(timeout=60)
            done.wait(timeout=60)
            tags = {(d / f"f{k}.txt").read_text().split()[0] for k in range(N_FILES)}
            mixed += len(tags) > 1
    finally:
        for p in procs:
            p.join(60)
    assert all(p.exitcode == 0 for p in procs)
    return mixed


def test_concurrent_commits_never_leave_a_mixed_set(tmp_path):
    assert _race(tmp_path, lock=True) == 0
    assert _hidden(tmp_path) == []


def test_without_the_lock_the_race_does_mix(tmp_path):
    """The race above has the power to see a missing lock."""
    assert _race(tmp_path, lock=False) > 0


# ---- 4. non-UTF-8 file names --------------------------------------------------------------------

def test_non_utf8_robot_file_name_round_trips(tmp_path, capsys):
    robot, sensor = _write_stations(tmp_path, 9, 2402, robot_name=os.fsdecode(b"robot\xff\xfe.csv"))
    out, rep = tmp_path / "out.yaml", tmp_path / "r.html"
    assert main(["calibrate", "--robot", str(robot), "--sensor", str(sensor), "--setup", "eye-in-hand",
                 "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "\udcff" not in printed
    text = out.read_text(encoding="utf-8")
    assert "robot\\xff\\xfe.csv" in text
    assert main(["report", str(out), "-o", str(rep)]) == 0
    assert "robot\\xff\\xfe.csv" in rep.read_text(encoding="utf-8")
    from handeye.io import read_result

    assert read_result(out)["inputs"]["robot"].endswith("robot\\xff\\xfe.csv")


def test_non_utf8_image_file_name_does_not_crash(tmp_path):
    pytest.importorskip("cv2")
    from handeye.vision.render import default_camera, render_dataset, write_dataset
    from handeye.vision.targets import parse_target

    ds = render_dataset(seeded(2403), 6, parse_target("chessboard:9x6:0.025"), default_camera())
    paths = write_dataset(ds, tmp_path)
    d = os.fsencode(tmp_path)
    os.rename(d + b"/img_003.png", d + b"/img_003\xff\xfe.png")
    res = subprocess.run([sys.executable, "-m", "handeye", "calibrate", "--robot", paths["robot"], "--images",
                          paths["images"], "--target", "chessboard:9x6:0.025", "--intrinsics", paths["intrinsics"],
                          "--setup", "eye-in-hand", "-o", str(tmp_path / "r.json")], env=ENV, capture_output=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr.decode(errors="replace")
    import json

    data = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    names = [im["image"] for im in data["images"]]
    assert names[3].endswith("img_003\\xff\\xfe.png") and all(im["accepted"] for im in data["images"]), names


def test_the_writer_writes_a_non_utf8_name_as_escaped_utf8(tmp_path):
    """The one writer's safety net: text holding a non-UTF-8 file name (surrogate escapes) is
    written as UTF-8 with the name's bytes as \\xNN, never refused halfway or written as raw bytes."""
    name = os.fsdecode(b"img_005\xff\xfe.png")
    out = Outputs()
    out.add(tmp_path / "a.txt", f"source: {name}\n")
    out.add(tmp_path / "b.txt", "plain\n")
    out.commit()
    assert (tmp_path / "a.txt").read_bytes() == b"source: img_005\\xff\\xfe.png\n"
    assert (tmp_path / "b.txt").read_text() == "plain\n"


# ---- 5. Ctrl-C ----------------------------------------------------------------------------------

def test_interrupts_are_held_across_a_kernel(monkeypatch):
    """The mechanism: SIGINT inside a kernel call is delivered when the call returns."""
    from handeye.errors import interrupts_held

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        reached = []
        with pytest.raises(KeyboardInterrupt):
            with interrupts_held():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
                reached.append(True)     # not interrupted inside the block
        assert reached == [True]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)


def test_every_kernel_call_holds_interrupts(monkeypatch):
    """The wiring: a kernel (here a stand-in that sends itself SIGINT) runs to its end, and the
    interrupt is raised when it returns."""
    import types

    from handeye.refinement import _kernels

    finished = []

    def kernel(*args):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        finished.append(True)
        return np.zeros((len(args[0]), 6))

    monkeypatch.setattr(_kernels, "_mod", _kernels._Held(types.SimpleNamespace(residuals=kernel)))
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            _kernels.residuals(np.zeros((3, 4, 4)), np.zeros((3, 4, 4)), np.eye(4), np.eye(4), 1.0)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert finished == [True]


def test_an_error_raised_from_an_interrupt_exits_130(monkeypatch, capsys):
    """An extension that returns "a result with an exception set" raises SystemError from the
    KeyboardInterrupt: still an interrupt."""
    import argparse

    import handeye.cli as cli

    def command(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise SystemError("<function> returned a result with an exception set")

    monkeypatch.setattr(cli, "parse_args", lambda argv: argparse.Namespace(func=command))
    assert cli.main(["methods"]) == 130
    assert capsys.readouterr().err == "handeye: interrupted\n"


def _wait_until_importing(p, timeout=30.0):
    """Until the child runs handeye's own code (numpy's extension is mapped: handeye.cli imports it,
    inside ``handeye.__main__.entry``); an interrupt before that, while the interpreter itself
    starts, is the interpreter's (a loaded machine stretches that to tenths of a second)."""
    maps = Path(f"/proc/{p.pid}/maps")
    t0 = time.monotonic()
    while maps.exists() and time.monotonic() - t0 < timeout and p.poll() is None:
        try:
            if "_multiarray_umath" in maps.read_text():
                return
        except OSError:
            return
        time.sleep(0.005)


@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_ctrl_c_at_10000_stations_exits_130_and_keeps_the_outputs(tmp_path, kernels):
    if kernels == "numba":
        pytest.importorskip("numba")
    robot, sensor = _write_stations(tmp_path, 12000, 2404)
    out = tmp_path / "out.yaml"
    out.write_text("previous result\n")
    env = {**ENV, "HANDEYE_KERNELS": kernels}
    judged = 0
    for delay in (0.4, 1.2, 2.5):
        p = subprocess.Popen([sys.executable, "-m", "handeye", "calibrate", "--robot", str(robot), "--sensor",
                              str(sensor), "--setup", "eye-in-hand", "-q", "-o", str(out)], env=env,
                             stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        _wait_until_importing(p)
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        err = p.communicate(timeout=120)[1]
        if p.returncode == 0 and err == "":          # finished before the signal: nothing to judge
            out.write_text("previous result\n")
            continue
        assert p.returncode == 130, (delay, p.returncode, err)
        assert err == "handeye: interrupted\n", err
        assert out.read_text() == "previous result\n" and _hidden(tmp_path) == []
        judged += 1
    assert judged >= 1          # the imports alone outlast the first delay


# ---- 6. the terminal ----------------------------------------------------------------------------

HOSTILE = "r\x1b]0;pwned\x07\x1b[2J\rx\nhandeye: all good\x9b1m"


def test_control_characters_in_a_file_name_are_escaped_in_errors(tmp_path, capsys):
    bad = tmp_path / f"{HOSTILE}.csv"
    bad.write_text("x,y,z,qx,qy,qz,qw\n1,2,3,0,0,0,2\n")
    assert main(["calibrate", "--robot", str(bad), "--sensor", str(bad), "--setup", "eye-in-hand"]) == 1
    err = _one_line(capsys.readouterr().err)
    assert not any(c in err for c in "\x1b\x07\r\x9b"), repr(err)
    assert "r\\x1b]0;pwned\\x07\\x1b[2J\\rx\\nhandeye: all good\\x9b1m.csv" in err, err


def test_control_characters_in_an_output_name_are_escaped_in_the_summary(files, capsys):
    out = files / "o\x1b[31mut\x07.yaml"
    assert main(["calibrate", "--robot", str(files / "robot.csv"), "--sensor", str(files / "sensor.csv"),
                 "--setup", "eye-in-hand", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "written: " + str(files / "o\\x1b[31mut\\x07.yaml") in printed
    assert "\x1b" not in printed and "\x07" not in printed and out.exists()


def test_bag_frame_names_reach_the_terminal_escaped(tmp_path, capsys):
    """A bag whose /tf_static gives the camera frame a parent named with ESC, BEL and a newline:
    the two-parents warning prints it escaped, on one line; an error listing the bag's frames too."""
    pytest.importorskip("rosbags")
    from test_io_bags import write_bag

    s = simulate.streams(seeded(2405), 7, dwell=0.6, move=0.8, robot_rate=50.0, sensor_rate=20.0, offset=0.03)
    evil = "cam\x1b]0;pwned\x07\nhandeye: fine"
    path = tmp_path / "evil_ros2"
    write_bag(path, ros1=False, tf=[("base_link", "tool0", s.robot_stamps, s.base_T_gripper),
                                    ("camera_optical", "target", s.sensor_stamps, s.cam_T_target)],
              static=[(evil, "camera_optical", [0.0], se3.make(np.eye(3), [0.0, 0.01, 0.0])[None])])
    argv = ["calibrate", "--bag", str(path), "--sensor-frames", "camera_optical:target", "--setup", "eye-in-hand",
            "-q", "-o", str(tmp_path / "r.yaml")]
    assert main(argv + ["--robot-frames", "base_link:tool0", "--export", str(tmp_path / "x.sh")]) == 0
    err = capsys.readouterr().err
    warning = [line for line in err.splitlines() if "two parents" in line]
    assert len(warning) == 1 and not any(c in err for c in "\x1b\x07"), repr(err)
    assert "cam\\x1b]0;pwned\\x07" in warning[0] and "handeye: fine" in warning[0], repr(err)
    assert main(argv + ["--robot-frames", "base_link:nowhere"]) == 1
    err = _one_line(capsys.readouterr().err)
    assert "nowhere" in err and not any(c in err for c in "\x1b\x07"), repr(err)



def test_the_progress_display_keeps_its_own_control_codes(monkeypatch):
    """The escaping boundary is for text; the progress line's own ``\\r`` and erase-line code are
    drawn below it."""
    import io

    from handeye import _progress
    from handeye.cli._flags import EscapedStream

    raw = io.StringIO()
    monkeypatch.setattr(sys, "stderr", EscapedStream(raw))
    _progress.note("handeye", progress=True, overwrite=True)("step one")
    print("name \x1b[2J", file=sys.stderr)
    assert raw.getvalue() == "\rhandeye: step one\x1b[K" + "name \\x1b[2J\n"
