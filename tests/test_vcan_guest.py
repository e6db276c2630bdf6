"""SocketCAN (vcan0) checks, run inside the QEMU guest of tools/vcan-guest.

This machine's kernel has no AF_CAN, so the checks run in one guest boot: a shell
script does every check and leaves its results in files in a pytest tmp folder,
which is the guest's current (read-write, host-visible) folder. Where vcan0
exists natively (`ip link show vcan0` works on the host), the same script runs
directly. If the guest cannot be prepared here (nothing to fetch), the tests skip.
"""

import os
import shutil
import socket
import subprocess
import tempfile
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TOOL = REPO / "tools" / "vcan-guest"
SCRIPT_RC = 37  # the check script ends with this status: it must come back through the tool

CHECKS = r"""
set -u
out=$1
py=$2
ip -details link show vcan0 > "$out/ip.txt" 2>&1

# (b) can-utils: candump in the background, cansend, one dump line
candump -L -n 1 -T 20000 vcan0 > "$out/candump.txt" 2> "$out/candump.err" &
dump=$!
i=0
while [ $i -lt 40 ] && [ ! -s "$out/candump.txt" ]; do
    cansend vcan0 123#DEADBEEF
    sleep 0.25
    i=$((i + 1))
done
wait $dump
echo "candump exit $?" >> "$out/candump.err"

# (c) python-can, socketcan interface, a second bus receives
"$py" - > "$out/pycan.txt" 2>&1 <<'EOF'
import can
rx = can.Bus(interface="socketcan", channel="vcan0")
tx = can.Bus(interface="socketcan", channel="vcan0")
tx.send(can.Message(arbitration_id=0x42, data=[1, 2, 3], is_extended_id=False))
m = rx.recv(timeout=20)
print("got", None if m is None else "%x %s %s" % (m.arbitration_id, list(m.data), m.is_extended_id))
tx.shutdown()
rx.shutdown()
EOF

# (d) a file written in the cwd's tree (the work folder is the cwd or inside it)
echo "written in the guest $(uname -r)" > "$(dirname "$out")/written.txt"
echo done > "$out/done.txt"
exit @RC@
""".replace("@RC@", str(SCRIPT_RC))


def _native_vcan():
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        return False
    ip = shutil.which("ip")
    return bool(ip) and subprocess.run([ip, "link", "show", "vcan0"],
                                       capture_output=True).returncode == 0


def _python():
    venv = REPO / ".venv" / "bin" / "python"
    return str(venv) if venv.exists() else sys.executable


def _guest_visible(path: Path) -> bool:
    """False for paths the guest hides under its own tmpfs (/tmp, /run, ...)."""
    return not any(path == d or d in path.parents for d in (Path("/tmp"), Path("/run")))


@pytest.fixture(scope="module")
def guest(tmp_path_factory):
    if _guest_visible(REPO):
        work = tmp_path_factory.mktemp("vcan-guest")
    else:  # a clone under /tmp (CI): the guest only sees the cwd, so work inside the repo
        work = Path(tempfile.mkdtemp(prefix=".vcan-guest-test-", dir=REPO))
    out = work / "results"
    out.mkdir()
    script = work / "checks.sh"
    script.write_text(CHECKS)
    if _native_vcan():
        cmd = ["sh", str(script), str(out), _python()]
        native = True
        if not shutil.which("cansend"):
            pytest.skip("native vcan0 but can-utils (cansend/candump) not installed")
    else:
        chk = subprocess.run([str(TOOL), "--check"], capture_output=True, text=True)
        if chk.returncode != 0:
            pytest.skip("tools/vcan-guest cannot run here: "
                        + " ".join(chk.stdout.split())[-200:])
        cmd = [str(TOOL), "sh", str(script), str(out), _python()]
        native = False
    env = dict(os.environ)
    env.setdefault("LCE_VCAN_TIMEOUT", "420")
    env["LCE_VCAN_TIMES"] = "1"
    r = subprocess.run(cmd, cwd=work if _guest_visible(REPO) else REPO,
                       capture_output=True, text=True, env=env, timeout=900)
    if not native and r.returncode == 125 and "cannot prepare the guest" in r.stderr:
        pytest.skip("tools/vcan-guest could not fetch its guest: "
                    + r.stderr.strip().splitlines()[-1][:200])

    def read(name):
        p = out / name
        return p.read_text() if p.exists() else ""

    res = {n: read(n) for n in ("ip.txt", "candump.txt", "candump.err", "pycan.txt", "done.txt")}
    res.update(rc=r.returncode, stdout=r.stdout, stderr=r.stderr, work=work, native=native)
    res["written.txt"] = read("../written.txt")
    print(r.stderr)  # boot/total times, shown with -s or on failure
    yield res
    if not _guest_visible(REPO):
        shutil.rmtree(work, ignore_errors=True)


def _ctx(g):
    return "rc=%s\nstdout:\n%s\nstderr:\n%s" % (g["rc"], g["stdout"][-2000:], g["stderr"][-2000:])


def test_exit_status_propagates(guest):
    assert guest["done.txt"].strip() == "done", _ctx(guest)
    assert guest["rc"] == SCRIPT_RC, _ctx(guest)


def test_vcan0_is_vcan_and_up(guest):
    ip = guest["ip.txt"]
    assert "vcan0" in ip, ip + _ctx(guest)
    first = ip.splitlines()[0]
    assert ",UP" in first or "<UP" in first, ip
    assert "link/can" in ip, ip
    assert any(line.split()[:1] == ["vcan"] for line in ip.splitlines()), ip


def test_can_utils_candump_sees_cansend(guest):
    lines = [ln for ln in guest["candump.txt"].splitlines() if ln.strip()]
    assert lines, guest["candump.err"] + _ctx(guest)
    fields = lines[0].split()
    assert fields[1:] == ["vcan0", "123#DEADBEEF"], lines


def test_python_can_socketcan_roundtrip(guest):
    assert guest["pycan.txt"].strip().splitlines()[-1:] == ["got 42 [1, 2, 3] False"], \
        guest["pycan.txt"] + _ctx(guest)


def test_file_written_in_guest_cwd_is_on_host(guest):
    text = guest["written.txt"]
    assert text, _ctx(guest)
    assert text.startswith("written in the guest "), text
    if not guest["native"]:
        assert "-amd64" in text, text  # written under the guest's Debian kernel


def test_failing_command_status_propagates():
    """A separate plain check of the tool: a command's own failure status (no CAN needed).

    Only where the guest is used and its cache is ready already (the module fixture
    above has prepared it), so it costs one short boot.
    """
    if _native_vcan():
        pytest.skip("vcan0 is native here: the guest tool is not used")
    chk = subprocess.run([str(TOOL), "--check"], capture_output=True, text=True)
    if chk.returncode != 0 or "(ready)" not in chk.stdout:
        pytest.skip("tools/vcan-guest cache not ready")
    r = subprocess.run([str(TOOL), "sh", "-c", "echo to-out; echo to-err >&2; exit 3"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r
    assert r.stdout == "to-out\n", r
    assert "to-err" in r.stderr, r


def _load_tool():
    """tools/vcan-guest as a module (it has no .py suffix; nothing runs on import)."""
    import importlib.machinery
    import importlib.util

    loader = importlib.machinery.SourceFileLoader("vcan_guest_tool", str(TOOL))
    spec = importlib.util.spec_from_loader(loader.name, loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


@pytest.mark.parametrize("mpl", [None, "/srv/proj/.mpl"])
def test_the_guest_command_gets_the_callers_matplotlib_folder(tmp_path, monkeypatch, mpl):
    """The guest's /tmp is new at every boot, so its default MPLCONFIGDIR there rebuilt matplotlib's font
    cache in every run; a caller's MPLCONFIGDIR (in the writable current folder) was not passed."""
    tool = _load_tool()
    for k in list(os.environ):
        if k == "MPLCONFIGDIR" or k.startswith(("LCE_", "CAN_")):
            monkeypatch.delenv(k)
    if mpl is not None:
        monkeypatch.setenv("MPLCONFIGDIR", mpl)
    monkeypatch.setenv("LCE_CACHE", "/srv/proj/cache")
    monkeypatch.setenv("UNRELATED_SECRET", "no")
    tool.write_ctl(str(tmp_path), "/cache", "/srv/proj", ["echo", "a b"])
    script = (tmp_path / "cmd.sh").read_text().splitlines()
    assert f"export MPLCONFIGDIR={mpl or '/tmp/lce-vcan-matplotlib'}" in script
    assert "export LCE_CACHE=/srv/proj/cache" in script and "export LCE_VCAN_GUEST=1" in script
    assert not any("UNRELATED_SECRET" in line for line in script)
    assert script[-2:] == ["cd /srv/proj || exit 125", "exec echo 'a b'"]


def _fake_cache(tool, root: Path, *, cached_roms: bool):
    """A cache folder with a cached QEMU's sysroot: its seabios, and its option ROMs only if asked."""
    cache = tool.Cache(str(root))
    (root / "root" / "usr" / "share" / "seabios").mkdir(parents=True)
    if cached_roms:
        (root / "root" / "usr" / "share" / "qemu").mkdir(parents=True)
        (root / "root" / "usr" / "share" / "qemu" / "linuxboot_dma.bin").write_bytes(b"rom")
    return cache


def _firmware_dirs(cmd: list[str]) -> list[str]:
    return [cmd[i + 1] for i, arg in enumerate(cmd) if arg == "-L"]


@pytest.mark.parametrize("cached_roms", [True, False])
def test_the_cached_qemu_finds_its_option_roms_in_the_cache_or_on_the_host(tmp_path, monkeypatch, cached_roms):
    """A host with qemu-system-data installed (CI installs qemu-system-arm) keeps the option ROMs out of the
    cache; -L pointed only into the cache, and QEMU then started without linuxboot_dma.bin and never booted
    the kernel: every guest run ended at the timeout with nothing printed."""
    tool = _load_tool()
    host = tmp_path / "host-qemu"
    host.mkdir()
    (host / "linuxboot_dma.bin").write_bytes(b"rom")
    monkeypatch.setattr(tool, "HOST_QEMU_FIRMWARE", (str(host), str(tmp_path / "no-host-seabios")))
    monkeypatch.setattr(tool, "host_qemu", lambda: None)
    cache = _fake_cache(tool, tmp_path / "cache", cached_roms=cached_roms)
    cmd, _ = tool.qemu_command(cache, str(tmp_path), "/")
    dirs = _firmware_dirs(cmd)
    with_rom = [d for d in dirs if (Path(d) / "linuxboot_dma.bin").exists()]
    assert with_rom, dirs
    assert with_rom[0] == (str(tmp_path / "cache" / "root" / "usr" / "share" / "qemu") if cached_roms else str(host))
    assert str(tmp_path / "cache" / "root" / "usr" / "share" / "seabios") in dirs


def test_no_option_rom_anywhere_is_a_clear_error_not_a_silent_timeout(tmp_path, monkeypatch):
    tool = _load_tool()
    monkeypatch.setattr(tool, "HOST_QEMU_FIRMWARE", (str(tmp_path / "none1"), str(tmp_path / "none2")))
    monkeypatch.setattr(tool, "host_qemu", lambda: None)
    cache = _fake_cache(tool, tmp_path / "cache", cached_roms=False)
    with pytest.raises(RuntimeError, match="linuxboot_dma.bin.*qemu-system-data"):
        tool.qemu_command(cache, str(tmp_path), "/")
