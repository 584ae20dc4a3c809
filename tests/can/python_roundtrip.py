"""A python-can round trip on a SocketCAN interface: two buses, one sends, the other receives.

Usage: /usr/bin/python3 python_roundtrip.py [CHANNEL]   (default vcan0; exit status 0 when the
receiver got every frame with the id, kind and data sent).
"""
import sys

import can


def main() -> int:
    channel = sys.argv[1] if len(sys.argv) > 1 else "vcan0"
    frames = [
        can.Message(arbitration_id=0x123, data=bytes.fromhex("DEADBEEF"), is_extended_id=False),
        can.Message(arbitration_id=0x1ABCDE01, data=bytes(range(8)), is_extended_id=True),
        can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False),
    ]
    with can.Bus(interface="socketcan", channel=channel) as rx, \
            can.Bus(interface="socketcan", channel=channel) as tx:
        for sent in frames:
            tx.send(sent)
            got = rx.recv(timeout=5.0)
            if got is None:
                print(f"python-can: nothing received for id {sent.arbitration_id:#x}")
                return 1
            same = (got.arbitration_id == sent.arbitration_id
                    and got.is_extended_id == sent.is_extended_id
                    and not got.is_remote_frame and bytes(got.data) == bytes(sent.data))
            print(f"python-can: sent {sent.arbitration_id:#x}#{bytes(sent.data).hex().upper()}"
                  f" got {got.arbitration_id:#x}#{bytes(got.data).hex().upper()}"
                  f"{'' if same else ' MISMATCH'}")
            if not same:
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
