"""`uqh-autopilot`: the flight stack on the simulator link, ground stations on UDP or
TCP links (docs/contract.md §2).

A thin shell: it moves bytes between sockets and the sans-IO SimPort and
VehicleServer, and keeps the wall clock for protocol timeouts. Sim time comes from
the sensor messages.
"""
from __future__ import annotations

import hashlib
import os
import select
import sys
import time

import yaml

from ..common.cli import EXIT_BAD_INPUT, OneLineParser, check_instance, gcs_ports, sim_port, stop_on_signals
from ..flight import FlightStack
from ..mavlink.links import LinkError, UdpLink, open_link
from ..mavlink.simlink import lockstep_core
from ..params import ParamError, Params
from .server import VehicleServer
from .simport import SimPort
from .storage import Storage

GCS_PERIOD_S = 0.005
SIM_DRAIN = 64         # sim datagrams handled per wake-up at most (the GCS links are served between)
# A lockstep whose sim time runs FAST_RATIO times faster than wall time (over RATE_WINDOW_S
# of wall time) is an unpaced simulator: pin to its core (simlink.lockstep_core); slower
# than SLOW_RATIO, or no step for IDLE_S, unpin.
FAST_RATIO, SLOW_RATIO, RATE_WINDOW_S, IDLE_S = 4.0, 2.0, 0.5, 1.0


def signing_key(text: str | None) -> bytes | None:
    """64 hex digits are the key itself; anything else is a passphrase (sha256, as
    MAVProxy's `signing setup`)."""
    if not text:
        return None
    try:
        if len(text) == 64:
            return bytes.fromhex(text)
    except ValueError:
        pass
    return hashlib.sha256(text.encode()).digest()


def build_parser():
    ap = OneLineParser(prog="uqh-autopilot", description="uqh autopilot: flight stack and MAVLink server")
    ap.add_argument("--sim", help="simulator link (default udpin:127.0.0.1:4560, + 10 N with --instance N)")
    ap.add_argument("--gcs", action="append", metavar="URL",
                    help="ground-station link, repeatable: udpin:, udp: (listen), udpout:, tcpin: (server, several "
                    "clients), tcp: (connect) HOST:PORT (default udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540, "
                    "+ 10 N with --instance N)")
    ap.add_argument("--params", help="parameter YAML (NAME: value)")
    ap.add_argument("--storage", metavar="DIR",
                    help="folder for the persisted parameters, mission, fence, rally points and signing key "
                    "(default: ./uqh-storage-PORT in the current folder, PORT the --sim link's port, as SITL "
                    "keeps eeprom.bin where it runs)")
    ap.add_argument("--no-storage", action="store_true",
                    help="persist nothing: every change is lost at exit (throw-away runs, tests)")
    ap.add_argument("--wipe", action="store_true",
                    help="start clean: delete the stored files in the storage folder first (as SITL's -w)")
    ap.add_argument("--signing-key", help="MAVLink 2 signing key: 64 hex digits or a passphrase")
    ap.add_argument("--sysid", type=int, default=None,
                    help="MAVLink system id, 1..255 (default: the stored SYSID_THISMAV, else 1)")
    ap.add_argument("--instance", type=int, metavar="N",
                    help="vehicle N of several on one machine, as SITL's -I N: every default port + 10 N "
                    "(sim 4560 + 10 N, ground stations 14550 + 10 N and 14540 + 10 N), SYSID_THISMAV N + 1 unless "
                    "set (--sysid, --params or stored), and so its own default storage folder (0..254; default 0)")
    ap.add_argument("--cpu", type=int, help="pin to this CPU core; give the simulator the same core for a "
                    "fast lockstep at --speed max (the hand-over within a core is far cheaper). Without it, a "
                    "fast lockstep picks the simulator's core itself (UQH_AUTOPIN=0: no)")
    return ap


DEFAULT_STORAGE = "uqh-storage-{port}"


def storage_folder(args) -> str | None:
    """--storage, else the per-instance default folder (its name from the --sim port,
    so that two autopilots started in one folder keep apart), None with --no-storage."""
    if getattr(args, "no_storage", False):
        if args.storage:
            raise ValueError("--storage and --no-storage: give one")
        return None
    if args.storage:
        return args.storage
    apply_instance(args)
    port = args.sim.rsplit(":", 1)[-1]
    if not port.isdigit():
        raise ValueError(f"--sim {args.sim}: no port to name the default storage folder")
    return DEFAULT_STORAGE.format(port=port)


def apply_instance(args) -> None:
    """--instance N: the default links of vehicle N (flags given explicitly stay)."""
    n = args.instance = check_instance(getattr(args, "instance", None))
    if args.sim is None:
        args.sim = f"udpin:127.0.0.1:{sim_port(n)}"
    if not args.gcs:
        args.gcs = [f"udpout:127.0.0.1:{p}" for p in gcs_ports(n)]


class Autopilot:
    def __init__(self, args):
        apply_instance(args)
        if args.sysid is not None and not 1 <= args.sysid <= 255:
            raise ValueError(f"--sysid: {args.sysid} outside 1..255")
        self._params_file = args.params
        self._instance = args.instance
        self.flight = FlightStack(self._new_params())
        for name, value in self.flight.p.items():     # --params: stored as a PARAM_SET would, and told
            warning = Params.range_warning(name, value)
            if warning:
                print(f"uqh-autopilot: --params: {warning}", file=sys.stderr)
        key = signing_key(args.signing_key)
        self.storage_dir = storage_folder(args)
        storage = Storage(self.storage_dir, lazy=not args.storage)
        if getattr(args, "wipe", False):
            storage.wipe()
        self.server = VehicleServer(self.flight, storage, sysid=args.sysid, signing_key=key,
                                    make_flight=lambda: FlightStack(self._new_params()))
        self.params = self.flight.p
        sysid = self.server.sysid
        self.sim = UdpLink(args.sim, sysid, 1)
        # udpout: the simulator is at that address; udpin: the first that sends valid steps
        self.simport = SimPort(self.flight, self.server, sysid, self.sim.parse,
                               peer=self.sim.peers[0] if self.sim.kind == "udpout" else None)
        # the core of a fast lockstep, chosen as the simulator chooses it (no --cpu)
        self._link_port = self.sim.port if self.sim.kind == "udpin" else self.sim.peers[0][1]
        self._affinity = os.sched_getaffinity(0)
        self._autopin = getattr(args, "cpu", None) is None
        self._pinned = None           # the core we pinned ourselves to
        self._window = None           # (wall, sim time) at the start of the rate window
        self._last_step_wall = None
        self.gcs = self._open_gcs_links(args.gcs, sysid)
        self.server.unix_offset = time.time() - time.monotonic()
        self.server.on_reboot.append(self._rebooted)
        self.server.on_sysid.append(self._sysid_changed)
        self._key = None
        self._sync_signing()
        self.running = True

    def _new_params(self) -> Params:
        p = Params.from_yaml(self._params_file) if self._params_file else Params()
        if self._instance and not self._sysid_in_file():
            # instance N is system N + 1 unless the parameter file sets it; a stored
            # SYSID_THISMAV (a PARAM_SET) still wins, loaded over this at boot
            p.set("SYSID_THISMAV", self._instance + 1)
        return p

    def _sysid_in_file(self) -> bool:
        if not self._params_file:
            return False
        data = yaml.safe_load(open(self._params_file)) or {}
        return isinstance(data, dict) and "SYSID_THISMAV" in data

    # -- ground-station links -------------------------------------------------------------
    def _open_gcs_links(self, urls, sysid):
        links = []
        try:
            for i, u in enumerate(urls):
                link = open_link(u, sysid, 1, link_id=i + 1)
                links.append(link)
                self.server.add_link(link, i)       # its stream rates are SR<i>_*
        except LinkError:
            for link in links:
                link.close()
            raise
        return links

    def _rebooted(self, flight) -> None:
        """PREFLIGHT_REBOOT_SHUTDOWN: the new flight stack takes the simulator link."""
        self.flight = flight
        self.params = flight.p
        self.simport.flight = flight

    def _sysid_changed(self, sysid: int) -> None:
        for link in self.gcs + [self.sim]:
            link.set_ids(sysid, 1)

    def _sync_signing(self):
        if self.server.signing_key != self._key:
            self._key = self.server.signing_key
            for g in self.gcs:
                g.set_signing(self._key)

    def _gcs_socks(self) -> dict:
        """socket -> link (a tcpin link's sockets change as clients come and go)."""
        return {s: g for g in self.gcs for s in g.socks()}

    def _serve_gcs(self, link, now) -> None:
        for msg, peer in link.recv():
            self._dispatch(self.server.handle(msg, link, peer, now))

    def _gcs_tick(self, now) -> None:
        for g in self.gcs:
            g.tick(now)

    def _dispatch(self, out):
        """Send, batched per link and peer in datagrams (or stream writes) of at most
        1400 bytes; each peer gets its own sequence numbers. A message that cannot be
        packed is logged, never raised."""
        if not out:
            return
        batches = {}
        for link, peer, msg in out:
            for g in ([link] if link is not None else self.gcs):
                try:
                    if peer is not None:
                        frames = {peer: g.pack_for(msg, peer)}
                    else:
                        frames = g.pack_all(msg)
                except Exception as e:
                    self.server.report_error(f"packing {msg.get_type()}", e, msg)
                    continue
                for p, data in frames.items():
                    b = batches.setdefault((g, p), [])
                    if sum(map(len, b)) + len(data) > 1400:
                        g.send_bytes(b"".join(b), p)
                        b.clear()
                    b.append(data)
        for (g, p), b in batches.items():
            if b:
                g.send_bytes(b"".join(b), p)
        self._sync_signing()

    def _sim_rx(self, sock, budget: int = SIM_DRAIN) -> bool:
        """Handle the sim datagrams waiting (at most budget); -> True if one stepped the
        flight stack. Answers go straight back to the sender (the bound simulator)."""
        stepped = False
        port = self.simport
        for _ in range(budget):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:          # ICMP from a peer that went away
                continue
            now = time.monotonic()
            answer = port.receive(data, addr, now)
            if answer is not None:
                try:
                    sock.sendto(answer, addr)
                except OSError:
                    pass
                if port.stepped:
                    stepped = True
                    self._lockstep_rate(now, port.sim_time_us)
        return stepped

    def _lockstep_rate(self, now: float, t_us: int) -> None:
        """Pin to the simulator's core while sim time runs much faster than wall time."""
        self._last_step_wall = now
        w = self._window
        if w is None or t_us < w[1]:
            self._window = (now, t_us)
        elif now - w[0] >= RATE_WINDOW_S:
            ratio = (t_us - w[1]) / 1e6 / (now - w[0])
            self._window = (now, t_us)
            if ratio >= FAST_RATIO:
                self._pin()
            elif ratio < SLOW_RATIO:
                self._unpin()

    def _pin(self) -> None:
        if not self._autopin or self._pinned is not None:
            return
        core = lockstep_core(self._link_port, self._affinity)
        if core is None:
            return
        try:
            os.sched_setaffinity(0, {core})
        except OSError:
            return
        self._pinned = core
        print(f"uqh-autopilot: fast lockstep: on core {core} with the simulator "
              f"(--cpu or UQH_AUTOPIN=0 to choose)", flush=True)

    def _unpin(self) -> None:
        if self._pinned is None:
            return
        try:
            os.sched_setaffinity(0, self._affinity)
        except OSError:
            return
        self._pinned = None

    def run(self):
        """One select over the sim and GCS sockets: the sim link is answered at once
        (lockstep: the next sensor step follows our answer), ground-station messages
        the moment they arrive; streams after every step and at least every
        GCS_PERIOD_S of wall time."""
        sim_sock = self.sim.sock
        next_poll = 0.0
        while self.running:
            gcs_socks = self._gcs_socks()
            socks = [sim_sock] + list(gcs_socks)
            stepped = False
            r, _, _ = select.select(socks, [], [], GCS_PERIOD_S)
            for sock in r:
                if sock is sim_sock:
                    stepped |= self._sim_rx(sock)
                else:
                    self._serve_gcs(gcs_socks[sock], time.monotonic())
            now = time.monotonic()
            if now >= next_poll or (stepped and self.server.wants_poll()):
                if now >= next_poll:
                    self._gcs_tick(now)
                next_poll = now + GCS_PERIOD_S
                self._dispatch(self.server.poll(now))
            if self._pinned is not None and not stepped and now - self._last_step_wall > IDLE_S:
                self._unpin()            # the simulator paused or went away
                self._window = None

    def sim_summary(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in self.simport.stats.items())


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.cpu is not None:
            os.sched_setaffinity(0, {args.cpu})
        ap = Autopilot(args)
    except (LinkError, ParamError, OSError, ValueError) as e:
        print(f"uqh-autopilot: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except yaml.YAMLError as e:
        where = getattr(e, "problem_mark", None)
        at = f" (line {where.line + 1})" if where is not None else ""
        print(f"uqh-autopilot: error: --params {args.params}: not valid YAML{at}", file=sys.stderr)
        return EXIT_BAD_INPUT

    stop_on_signals(ap)
    stored = f"storage {ap.storage_dir}" if ap.storage_dir else "no storage"
    print(f"uqh-autopilot: system {ap.server.sysid}, sim {args.sim}, gcs {', '.join(g.url for g in ap.gcs)}, "
          f"{stored}", flush=True)
    ap.run()
    print(f"uqh-autopilot: sim link: {ap.sim_summary()}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
