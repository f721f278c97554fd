"""dronekit-sitl's SITL launcher, replaced: starts uqh-sitl + uqh-autopilot with a
tcpin:127.0.0.1:5760 ground-station link, as ArduCopter's SITL serves 5760."""
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time


class SITL:
    def __init__(self, *a, **k):
        self.procs = []
        self.dir = None

    def download(self, *a, **k):
        return None

    def launch(self, args, await_ready=False, restart=False, **k):
        home = "-35.363261,149.165230,584"
        inst = 0
        for a in args:
            if a.startswith("--home="):
                home = ",".join(a.split("=", 1)[1].split(",")[:3])
            if a.startswith("-I"):
                inst = int(a[2:] or 0)
        self.dir = tempfile.mkdtemp(prefix="uqh-dk-")
        port = 5760 + 10 * inst
        log = open(os.path.join(self.dir, "log.txt"), "w")
        py = sys.executable
        self.procs.append(subprocess.Popen([py, "-m", "autopilot", "--instance", str(inst), "--no-storage",
                                            "--gcs", f"tcpin:127.0.0.1:{port}"], stdout=log, stderr=log, cwd=self.dir))
        self.procs.append(subprocess.Popen([py, "-m", "uqh_sitl.cli", "--instance", str(inst), "--home", home,
                                            "--speed", os.environ.get("SITL_SPEEDUP", "1")],
                                           stdout=log, stderr=log, cwd=self.dir))
        end = time.monotonic() + 20
        while await_ready and time.monotonic() < end:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                time.sleep(0.1)

    def stop(self):
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.procs = []
        if self.dir:
            shutil.rmtree(self.dir, ignore_errors=True)
