"""A third-party client of the aifm shm protocol written with the PyPI ``iceoryx2`` package
alone (no ``aifm`` import), following ``docs/shm_protocol.md``.

``tests/transports/shm/test_shm.py`` runs it in a separate process (this module is a script:
importing it imports nothing but the standard library, so pytest can collect it harmlessly;
never load ``iceoryx2`` and ``aifm._core`` in one process, they break each other's liveness
tracking).

    python tests/transports/shm/test_shm_thirdparty.py --run RUN [--shard 0] [--steps 20]
        [--seed 7] [--malformed]

Prints one JSON object: the target names, the reset observation and targets, and per-step
observations, rewards, flags and targets (when the reply carries them) as hex strings of their
bytes (so the caller can compare bits), and with ``--malformed`` the status codes the server
replied to malformed requests.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import sys
import time

ALIGN = 64
PROTOCOL = 2
LAYOUT_TAG = "act24-obs48-ctl32-sec64-t6-m14-g2"
TERMS_STRIDE, METRICS_STRIDE, TARGETS_STRIDE = 6, 14, 2
FLAG_ANY_DONE, FLAG_TARGETS = 1, 2
OP_ATTACH, OP_MAKE, OP_RESET, OP_SPACES, OP_CLOSE, OP_STATE = 1, 2, 3, 4, 5, 6


class ActHeader(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("n_envs", ctypes.c_uint32),
        ("act_dim", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "AifmActHeaderV1"


class ObsHeader(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("instance", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("status", ctypes.c_uint32),
        ("n_envs", ctypes.c_uint32),
        ("obs_dim", ctypes.c_uint32),
        ("n_terms", ctypes.c_uint32),
        ("n_metrics", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "AifmObsHeaderV1"


class CtlHeader(ctypes.Structure):
    _fields_ = [
        ("request_id", ctypes.c_uint64),
        ("instance", ctypes.c_uint64),
        ("op", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("shard", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "AifmCtlHeaderV1"


def align_up(x: int) -> int:
    return (x + ALIGN - 1) // ALIGN * ALIGN


def layout(n: int, d: int) -> dict[str, int]:
    """Section offsets of an observation payload (docs/shm_protocol.md, "Observation")."""
    sizes = [
        ("obs", n * d * 4),
        ("final_obs", n * d * 4),
        ("rewards", n * 8),
        ("terms", n * TERMS_STRIDE * 8),
        ("metrics", n * METRICS_STRIDE * 8),
        ("targets", n * TARGETS_STRIDE * 8),
        ("terminated", n),
        ("truncated", n),
        ("diverged", n),
        ("done", n),
        ("is_success", n),
        ("was_reset", n),
    ]
    out, off = {}, 0
    for name, size in sizes:
        out[name] = off
        off = align_up(off + size)
    out["total"] = off
    return out


def reset_layout(n: int, d: int) -> dict[str, int]:
    """Offsets of an OK RESET reply (docs/shm_protocol.md, "RESET reply")."""
    targets = align_up(n * d * 4)
    return {"obs": 0, "targets": targets, "total": align_up(targets + n * TARGETS_STRIDE * 8)}


def target_rows(data: bytes, off: int, n: int, nt: int) -> str:
    """The used columns of the ``n`` rows of a targets section at ``off``, as hex."""
    row = TARGETS_STRIDE * 8
    return b"".join(data[off + i * row : off + i * row + nt * 8] for i in range(n)).hex()


class Client:
    """The protocol over PyPI iceoryx2: one shard."""

    def __init__(self, run: str, shard: int) -> None:
        import iceoryx2 as iox2

        self.iox2 = iox2
        uid = os.geteuid()
        cfg = iox2.config.default()
        root = os.environ.get("AIFM_SHM_ROOT") or f"/tmp/aifm-shm-{uid}"
        prefix = os.environ.get("AIFM_SHM_PREFIX") or f"aifm{uid}_"
        cfg.global_cfg.root_path = iox2.Path.new(root.rstrip("/") + "/")
        cfg.global_cfg.prefix = iox2.FileName.new(prefix)
        self.node = (
            iox2.NodeBuilder.new()
            .config(cfg)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        base = f"aifm/v{PROTOCOL}/{run}/s{shard}/"
        verifier = (
            iox2.AttributeVerifier.new()
            .require(iox2.AttributeKey.new("aifm.protocol"), iox2.AttributeValue.new(str(PROTOCOL)))
            .require(iox2.AttributeKey.new("aifm.layout"), iox2.AttributeValue.new(LAYOUT_TAG))
        )
        u8 = iox2.Slice[ctypes.c_uint8]
        ctl = (
            self.node.service_builder(iox2.ServiceName.new(base + "ctl"))
            .request_response(u8, u8)
            .request_header(CtlHeader)
            .response_header(CtlHeader)
            .open_with_attributes(verifier)
        )
        self.ctl = ctl.client_builder().initial_max_slice_len(1 << 16).create()
        act = (
            self.node.service_builder(iox2.ServiceName.new(base + "act"))
            .publish_subscribe(iox2.Slice[ctypes.c_float])
            .user_header(ActHeader)
            .open_with_attributes(verifier)
        )
        attrs = {a.key.to_string(): a.value.to_string() for a in act.attributes.values}
        self.n = int(attrs["aifm.num_envs"])
        self.env_offset = int(attrs["aifm.env_offset"])
        self.pub = act.publisher_builder().initial_max_slice_len(self.n * 2 + 64).create()
        obs = (
            self.node.service_builder(iox2.ServiceName.new(base + "obs"))
            .publish_subscribe(u8)
            .user_header(ObsHeader)
            .open_with_attributes(verifier)
        )
        self.sub = obs.subscriber_builder().create()
        self.notifier = (
            self.node.service_builder(iox2.ServiceName.new(base + "act"))
            .event()
            .open()
            .notifier_builder()
            .create()
        )
        self.listener = (
            self.node.service_builder(iox2.ServiceName.new(base + "obs"))
            .event()
            .open()
            .listener_builder()
            .create()
        )
        self.request_id = 0
        self.seq = 0
        self.d = 0

    # -------------------------------------------------------------- control plane
    def request(self, op: int, body: bytes, timeout: float = 30.0) -> tuple[int, bytes]:
        self.request_id += 1
        req = self.ctl.loan_slice_uninit(max(len(body), 1) if body else 0)
        h = req.user_header().contents
        h.request_id, h.instance, h.op, h.status, h.shard, h.reserved = (
            self.request_id, 0, op, 0, 0, 0,
        )  # fmt: skip
        if body:
            ctypes.memmove(req.payload_ptr, body, len(body))
        pending = req.assume_init().send()
        self.notifier.notify()
        deadline = time.monotonic() + timeout
        while True:
            resp = pending.receive()
            if resp is not None:
                rh = resp.user_header().contents
                assert rh.request_id == self.request_id and rh.op == op
                n = resp.header.number_of_elements
                data = ctypes.string_at(resp.payload_ptr, n)
                return rh.status, data
            if time.monotonic() > deadline:
                raise TimeoutError(f"no response to op {op}")
            self.listener.timed_wait(self.iox2.Duration.from_millis(50))

    def attach(self) -> dict:
        body = {"protocol": PROTOCOL, "layout": LAYOUT_TAG}
        st, data = self.request(OP_ATTACH, json.dumps(body).encode())
        assert st == 0, data
        info = json.loads(data)
        assert info["targets_stride"] == TARGETS_STRIDE
        self.d = int(info["obs_dim"])
        self.target_names = list(info["target_names"])
        self.seq = 0
        return info

    def reset(self, seeds: list[int | None]) -> bytes:
        st, data = self.request(OP_RESET, json.dumps({"seeds": seeds}).encode())
        assert st == 0, data
        return data

    # ----------------------------------------------------------------- data plane
    def send_actions(self, values: list[float], seq: int | None = None, n: int | None = None):
        self.seq += 1
        s = self.pub.loan_slice_uninit(len(values))
        h = s.user_header().contents
        h.seq = self.seq if seq is None else seq
        h.n_envs = self.n if n is None else n
        h.act_dim, h.flags, h.reserved = 2, 0, 0
        arr = (ctypes.c_float * len(values))(*values)
        ctypes.memmove(s.payload_ptr, arr, ctypes.sizeof(arr))
        s.assume_init().send()
        self.notifier.notify()
        return h.seq

    def receive(self, seq: int, timeout: float = 30.0) -> tuple[ObsHeader, bytes]:
        deadline = time.monotonic() + timeout
        while True:
            smp = self.sub.receive()
            if smp is not None:
                h = ObsHeader.from_buffer_copy(smp.user_header().contents)
                data = ctypes.string_at(smp.payload_ptr, smp.header.number_of_elements)
                if h.seq == seq:
                    return h, data
                continue
            if time.monotonic() > deadline:
                raise TimeoutError(f"no reply to seq {seq}")
            self.listener.timed_wait(self.iox2.Duration.from_millis(50))


class OldCtlHeader(ctypes.Structure):
    """A CtlHeader of another layout under the same type name (an incompatible build)."""

    _fields_ = [("request_id", ctypes.c_uint64), ("op", ctypes.c_uint32)]

    @staticmethod
    def type_name() -> str:
        return "AifmCtlHeaderV1"


def fake_server(run: str, kind: str) -> int:
    """Create the services of a server of the previous protocol version (``v1``), another
    header layout (``layout``) or another layout tag (``attrs``), print READY, and wait for
    stdin to close."""
    import iceoryx2 as iox2

    uid = os.geteuid()
    cfg = iox2.config.default()
    root = os.environ.get("AIFM_SHM_ROOT") or f"/tmp/aifm-shm-{uid}"
    cfg.global_cfg.root_path = iox2.Path.new(root.rstrip("/") + "/")
    cfg.global_cfg.prefix = iox2.FileName.new(os.environ.get("AIFM_SHM_PREFIX") or f"aifm{uid}_")
    node = (
        iox2.NodeBuilder.new()
        .config(cfg)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    version = "1" if kind == "v1" else str(PROTOCOL)
    if kind == "v1":
        tag = "act24-obs48-ctl32-sec64-t6-m12"  # protocol v1's layout
    else:
        tag = "old-layout" if kind == "attrs" else LAYOUT_TAG
    spec = iox2.AttributeSpecifier.new()
    for k, v in [
        ("aifm.protocol", version),
        ("aifm.layout", tag),
        ("aifm.shard", "0"),
        ("aifm.num_shards", "1"),
        ("aifm.env_offset", "0"),
        ("aifm.num_envs", "2"),
        ("aifm.total_envs", "2"),
    ]:
        spec = spec.define(iox2.AttributeKey.new(k), iox2.AttributeValue.new(v))
    header = OldCtlHeader if kind == "layout" else CtlHeader
    u8 = iox2.Slice[ctypes.c_uint8]
    svc = (
        node.service_builder(iox2.ServiceName.new(f"aifm/v{version}/{run}/s0/ctl"))
        .request_response(u8, u8)
        .request_header(header)
        .response_header(header)
        .create_with_attributes(spec)
    )
    server = svc.server_builder().create()
    print("READY", flush=True)
    sys.stdin.read()
    del server, svc, node
    return 0


def actions_for(n: int, t: int, offset: int) -> list[float]:
    """Deterministic actions (the same formula as tests/transports/shm/test_shm.py:tp_actions)."""
    out = []
    for i in range(offset, offset + n):
        out += [((i * 7 + t * 3) % 11) / 10.0 - 0.5, ((i * 5 + t) % 13) / 12.0 - 0.5]
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", required=True)
    ap.add_argument("--shard", type=int, default=0)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--malformed", action="store_true")
    ap.add_argument("--fake", choices=["v1", "layout", "attrs"])
    args = ap.parse_args()
    assert "aifm" not in sys.modules
    if args.fake:
        return fake_server(args.run, args.fake)
    c = Client(args.run, args.shard)
    info = c.attach()
    out: dict = {"n": c.n, "obs_dim": c.d, "env_offset": c.env_offset, "shard": info["shard"]}
    nt = len(c.target_names)
    out["target_names"] = c.target_names
    seeds = [args.seed + c.env_offset + i for i in range(c.n)]
    reply = c.reset(seeds)
    rl = reset_layout(c.n, c.d)
    assert len(reply) == rl["total"]
    out["reset_obs"] = reply[rl["obs"] : rl["obs"] + c.n * c.d * 4].hex()
    out["reset_targets"] = target_rows(reply, rl["targets"], c.n, nt)
    lay = layout(c.n, c.d)
    steps = []
    for t in range(args.steps):
        seq = c.send_actions(actions_for(c.n, t, c.env_offset))
        h, data = c.receive(seq)
        assert h.status == 0, data
        assert len(data) == lay["total"]
        steps.append(
            {
                "obs": data[lay["obs"] : lay["obs"] + c.n * c.d * 4].hex(),
                "rewards": data[lay["rewards"] : lay["rewards"] + c.n * 8].hex(),
                "terminated": data[lay["terminated"] : lay["terminated"] + c.n].hex(),
                "truncated": data[lay["truncated"] : lay["truncated"] + c.n].hex(),
                "was_reset": data[lay["was_reset"] : lay["was_reset"] + c.n].hex(),
                "targets": (
                    target_rows(data, lay["targets"], c.n, nt) if h.flags & FLAG_TARGETS else None
                ),
            }
        )
    out["steps"] = steps
    if args.malformed:
        codes = {}
        # wrong number of actions for the shard
        seq = c.send_actions([0.0] * (c.n * 2 + 2))
        codes["short_payload"] = c.receive(seq)[0].status
        # header claims another env count
        seq = c.send_actions([0.0] * (c.n * 2), n=c.n + 1)
        codes["bad_n_envs"] = c.receive(seq)[0].status
        # a sequence number out of order (not consumed: the next in-order seq still works)
        bad = c.seq + 100
        c.send_actions([0.0] * (c.n * 2), seq=bad)
        c.seq -= 1
        codes["bad_seq"] = c.receive(bad)[0].status
        # a non-finite action
        seq = c.send_actions([float("nan")] + [0.0] * (c.n * 2 - 1))
        codes["nan_action"] = c.receive(seq)[0].status
        codes["unknown_op"] = c.request(99, b"")[0]
        codes["bad_json"] = c.request(OP_RESET, b"{not json")[0]
        codes["bad_seeds"] = c.request(OP_RESET, json.dumps({"seeds": [1]}).encode())[0]
        codes["bad_field"] = c.request(OP_MAKE, json.dumps({"colour": "red"}).encode())[0]
        codes["bad_config"] = c.request(
            OP_MAKE, json.dumps({"config": {"max_episode_steps": -3}}).encode()
        )[0]
        codes["bad_task"] = c.request(OP_MAKE, json.dumps({"task": "swimming"}).encode())[0]
        # the shard still works after all that
        seq = c.send_actions(actions_for(c.n, 0, c.env_offset))
        codes["step_after"] = c.receive(seq)[0].status
        out["codes"] = codes
    c.request(OP_CLOSE, json.dumps({"shutdown": False}).encode())
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
