"""A CANopen master on the ``canopen`` package, loading tiltcan's shipped EDS (its own process).

    python canopen_master.py CAN NODE OUT.json phase1|phase2
phase1: SDO reads, NMT operational/stopped with TPDO1 counts, preset, 0x1010 store, bad requests.
phase2 (after a restart): 0x6010 and 0x6013 again.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import canopen
from canopen.sdo import SdoAbortedError

import tiltcan.profiles.canopen.device as device


def _collect(network: canopen.Network, cob_id: int, seconds: float) -> list[tuple[float, bytes]]:
    got: list[tuple[float, bytes]] = []
    network.subscribe(cob_id, lambda cid, data, t: got.append((t, bytes(data))))
    time.sleep(seconds)
    network.unsubscribe(cob_id)
    return got


def _collect_after_stop(network, node, cob_id: int, seconds: float) -> list[tuple[float, bytes]]:
    got: list[tuple[float, bytes]] = []
    network.subscribe(cob_id, lambda cid, data, t: got.append((t, bytes(data))))
    node.nmt.state = "STOPPED"
    time.sleep(seconds)
    network.unsubscribe(cob_id)
    return got


def _abort(fn) -> str:
    try:
        fn()
    except SdoAbortedError as exc:
        return f"0x{exc.code:08X}"
    return "no abort"


def main(channel: str, node_id: int, out: str, phase: str) -> None:
    network = canopen.Network()
    network.connect(interface="socketcan", channel=channel)
    node = network.add_node(node_id, str(device.EDS))  # the EDS shipped in the package
    res: dict[str, object] = {"eds": str(device.EDS)}
    try:
        beats = _collect(network, 0x700 + node_id, 3.5)
        res["heartbeats"] = [t for t, _ in beats]
        res["heartbeat_state"] = beats[-1][1].hex() if beats else None
        res["device_type"] = node.sdo[0x1000].raw
        res["slope"] = node.sdo[0x6010].raw
        res["resolution"] = node.sdo[0x6000].raw
        res["offset"] = node.sdo[0x6013].raw
        if phase == "phase1":
            node.nmt.state = "OPERATIONAL"
            res["tpdo_operational"] = [(t, d.hex()) for t, d in _collect(network, 0x180 + node_id, 1.0)]
            t_stop = time.time()  # the same clock as the frames' kernel timestamps
            stopped = _collect_after_stop(network, node, 0x180 + node_id, 1.2)
            # the frames tiltcan sent before it read the command (its next wake-up: 10 ms) are not "after"
            res["tpdo_stopped"] = sum(1 for t, _ in stopped if t > t_stop + 0.05)
            res["tpdo_last_after_stop_ms"] = max([1000 * (t - t_stop) for t, _ in stopped], default=None)
            node.nmt.state = "PRE-OPERATIONAL"
            time.sleep(0.1)
            res["preset_written"] = 1000
            node.sdo[0x6012].raw = 1000  # 10.00 deg: the set-zero
            time.sleep(0.1)
            res["slope_after_preset"] = node.sdo[0x6010].raw
            res["offset_after_preset"] = node.sdo[0x6013].raw
            node.sdo[0x1010][1].raw = 0x65766173  # "save"
            res["unknown_object"] = _abort(lambda: node.sdo.upload(0x2000, 0))
            res["no_subindex"] = _abort(lambda: node.sdo.upload(0x6010, 9))
            res["oversized"] = _abort(lambda: node.sdo.download(0x6012, 0, b"x" * 100, force_segment=True))
            res["read_only"] = _abort(lambda: node.sdo.download(0x6010, 0, b"\x01\x00"))
            res["still_answers"] = node.sdo[0x1000].raw
    finally:
        network.disconnect()
        Path(out).write_text(json.dumps(res))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4])
