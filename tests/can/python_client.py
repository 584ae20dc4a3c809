"""A third party's client of the ldm CAN protocol, written from docs/can/protocol.md alone (no
import of the project's code): python-can on SocketCAN, every frame packed and unpacked with
struct / int.from_bytes by the document's bit layout.

Moves a node to a target (Move, profile 0 optimal), waits for a Heartbeat that says idle (state 1)
with move_done 1, asks for its Status with a remote frame and checks position_um and target_um,
then reads a parameter with GetParam and checks the ParamValue answer.

Usage: /usr/bin/python3 python_client.py CHANNEL NODE TARGET_UM PARAM EXPECTED_VALUE [TIMEOUT_S]
Prints "figure python_client_position_error E um (limit 5)" and one line per step; exit status
0 when every check passed, 1 otherwise (an Error frame from the node, a timeout, a wrong value).
"""
import struct
import sys
import time

import can

# protocol.md, "Frames and identifiers": identifier = node << 5 | command.
HEARTBEAT, ERROR, MOVE, GET_PARAM, PARAM_VALUE, STATUS = 0x01, 0x03, 0x04, 0x09, 0x0B, 0x0D
STATES = {0: "safe", 1: "idle", 2: "moving", 3: "fault"}
POSITION_TOLERANCE_UM = 5  # the Status rounds to 1 um; the node's estimate of an ideal plant


def frame_id(node, command):
    return node << 5 | command


def data_frame(node, command, data):
    return can.Message(arbitration_id=frame_id(node, command), is_extended_id=False, data=data)


def remote_frame(node, command, dlc):
    return can.Message(arbitration_id=frame_id(node, command), is_extended_id=False,
                       is_remote_frame=True, dlc=dlc)


class Refused(Exception):
    pass


def receive(bus, node, wanted, deadline):
    """The next data frame of `node` with command `wanted`; an Error frame of that node raises."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"no frame {frame_id(node, wanted):#05x} from node {node}")
        msg = bus.recv(timeout=min(left, 0.1))
        if msg is None or msg.is_remote_frame or msg.is_extended_id or msg.is_error_frame:
            continue
        if msg.arbitration_id == frame_id(node, ERROR) and len(msg.data) == 4:
            # Error: command uint8, reason uint8, detail uint16 (little-endian).
            command, reason, detail = struct.unpack("<BBH", bytes(msg.data))
            raise Refused(f"node {node} refused command {command:#04x}: reason {reason}, detail {detail}")
        if msg.arbitration_id == frame_id(node, wanted):
            return msg


def main(argv):
    if len(argv) not in (6, 7):
        print("usage: python_client.py CHANNEL NODE TARGET_UM PARAM EXPECTED_VALUE [TIMEOUT_S]", file=sys.stderr)
        return 2
    channel, node, target_um, param, expected = argv[1], int(argv[2]), int(argv[3]), int(argv[4]), int(argv[5])
    timeout_s = float(argv[6]) if len(argv) == 7 else 20.0
    ok = True
    with can.Bus(interface="socketcan", channel=channel) as bus:
        # Move: target_um int32 (bits 0..31), profile uint8 (bits 32..39), robust_omega_pct and
        # robust_zeta_pct uint8 (bits 40..47, 48..55; 0 but for the robust profile), 7 bytes.
        move = struct.pack("<iBBB", target_um, 0, 0, 0)
        bus.send(data_frame(node, MOVE, move))
        sent = time.monotonic()
        print(f"python_client: sent Move {frame_id(node, MOVE):03X}#{move.hex().upper()} (to {target_um} um)")

        # Heartbeat: state uint8, fault uint8, move_done bit 16, seq uint8 (byte 3), 4 bytes. A
        # heartbeat sent before the node took the Move still describes the previous move, so
        # wait for one that came 50 ms or more after it (the node takes a command within a tick
        # or two), asking for one with a remote frame (any length) every 100 ms.
        deadline = sent + timeout_s
        asked = 0.0
        while True:
            now = time.monotonic()
            if now > deadline:
                print(f"python_client: FAIL: no heartbeat 'idle, move done' within {timeout_s} s")
                return 1
            if now - asked >= 0.1:
                bus.send(remote_frame(node, HEARTBEAT, 4))
                asked = now
            try:
                msg = receive(bus, node, HEARTBEAT, min(deadline, now + 0.1))
            except TimeoutError:
                continue
            if len(msg.data) != 4:
                print(f"python_client: FAIL: a heartbeat of {len(msg.data)} bytes")
                return 1
            state, fault, flags, seq = msg.data
            if STATES.get(state) == "fault":
                print(f"python_client: FAIL: node {node} in fault {fault}")
                return 1
            if time.monotonic() - sent >= 0.05 and STATES.get(state) == "idle" and flags & 1:
                print(f"python_client: heartbeat state idle, fault {fault}, move_done 1, seq {seq}"
                      f" after {time.monotonic() - sent:.2f} s")
                break

        # Status by a remote frame: position_um int24 (bytes 0..2), target_um int24 (3..5),
        # duty_pct_x100 int16 (6..7).
        bus.send(remote_frame(node, STATUS, 8))
        msg = receive(bus, node, STATUS, time.monotonic() + 5.0)
        data = bytes(msg.data)
        position = int.from_bytes(data[0:3], "little", signed=True)
        target = int.from_bytes(data[3:6], "little", signed=True)
        duty = int.from_bytes(data[6:8], "little", signed=True)
        error = abs(position - target_um)
        print(f"python_client: Status position {position} um, target {target} um, duty {duty / 100:.2f} %")
        print(f"figure python_client_position_error {error} um (limit {POSITION_TOLERANCE_UM})")
        if error > POSITION_TOLERANCE_UM or target != target_um:
            print(f"python_client: FAIL: at {position} um, target {target} um; expected {target_um} +- "
                  f"{POSITION_TOLERANCE_UM}, {target_um}")
            ok = False

        # GetParam: param uint16, 2 bytes; answered by ParamValue: param uint16, value int32, 6 bytes.
        bus.send(data_frame(node, GET_PARAM, struct.pack("<H", param)))
        deadline = time.monotonic() + 5.0
        while True:
            msg = receive(bus, node, PARAM_VALUE, deadline)
            if len(msg.data) == 6:
                got_param, value = struct.unpack("<Hi", bytes(msg.data))
                if got_param == param:
                    break
        print(f"python_client: GetParam {param}: ParamValue {value}")
        if value != expected:
            print(f"python_client: FAIL: parameter {param} is {value}, expected {expected}")
            ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv))
    except (Refused, TimeoutError) as e:
        print(f"python_client: FAIL: {e}")
        sys.exit(1)
