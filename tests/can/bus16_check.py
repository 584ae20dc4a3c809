"""The bus log of test_bus16_vcan.sh against the 16 nodes' own counts: no frame lost, every request
answered, the bus load.

Usage: /usr/bin/python3 bus16_check.py DUMP STATE_DIR NODES TARGETS_UM MASSES_KG
  DUMP: candump -L of the whole run (started before the first node, stopped after the last one
  ended); STATE_DIR: node<N>.json, each node's --state-out; NODES: the count (1..N); TARGETS_UM,
  MASSES_KG: comma-separated, node 1's first (each plant the default plant's ideal model with that
  mass). Written from docs/can/protocol.md (ids node << 5 | command).

Checks, per node N (each a figure line, and a FAIL line for a node that breaks it):
  - the frames it sent (its --state-out frames_sent) are all in the log, from its ids (Heartbeat,
    Error, ParamValue, Status data frames), and the frames a host sent to it or to the broadcast
    in the log are all received (its frames_received);
  - heartbeat seq continuity: seq is a u8 counter incremented per heartbeat, starting at 0, so a
    gap means a heartbeat lost;
  - every GetParam is answered by a ParamValue of the same parameter, every remote Status frame by
    a Status; no Error frame (nothing is refused);
  - the plant, when the node's stop turned its bridge off, is within 5 um of the node's target
    (x_m and v_mps in --state-out taken back over the ticks it ran free: plant_at_stop.py).
  The bus load: each frame's bits on a classic CAN bus (SOF, 11-bit id, RTR, IDE, r0, DLC, data,
  CRC-15 with stuff bits counted exactly after every 5 equal bits, then CRC delimiter, ACK slot and
  delimiter, EOF and the 3-bit intermission: 47 + 8 x len + stuffing), summed over the run and
  over the busiest 100 ms, divided by what 500 kbit/s carries in that time.
Exit status 0 when every check passed, 1 otherwise.
"""
import json
import os
import re
import sys

sys.dont_write_bytecode = True  # nothing written next to the sources
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import plant_at_stop  # noqa: E402 (next to this file)

HEARTBEAT, ERROR, GET_PARAM, PARAM_VALUE, STATUS = 0x01, 0x03, 0x09, 0x0B, 0x0D
NODE_SENDS = {HEARTBEAT, ERROR, PARAM_VALUE, STATUS}
BITRATE = 500_000
POSITION_TOLERANCE_UM = 5
LINE = re.compile(r"^\((\d+)\.(\d{6})\) \S+ ([0-9A-F]{3})#(R\d?|[0-9A-F]*)$")


def crc15(bits):
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def frame_bits(can_id, remote, data, dlc):
    """Bits on the wire of a classic base frame, stuff bits included, intermission included."""
    bits = [0]  # SOF
    bits += [(can_id >> (10 - i)) & 1 for i in range(11)]
    bits += [1 if remote else 0, 0, 0]  # RTR, IDE, r0
    bits += [(dlc >> (3 - i)) & 1 for i in range(4)]
    for byte in ([] if remote else data):
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    c = crc15(bits)
    bits += [(c >> (14 - i)) & 1 for i in range(15)]
    stuffed, run, last = 0, 0, None
    for b in bits:  # stuffing from SOF to the end of the CRC; a stuff bit starts a new run
        if b == last:
            run += 1
        else:
            run, last = 1, b
        if run == 5:
            stuffed += 1
            last, run = 1 - b, 1
    return len(bits) + stuffed + 1 + 2 + 7 + 3  # CRC delimiter, ACK slot + delimiter, EOF, IFS


def main(argv):
    dump_path, state_dir, nodes = argv[1], argv[2], int(argv[3])
    targets = [int(t) for t in argv[4].split(",")]
    masses = [float(m) for m in argv[5].split(",")]
    frames = []
    drops = []
    for line in open(dump_path):
        line = line.rstrip("\n")
        if line.startswith("DROPCOUNT"):
            drops.append(line)
            continue
        m = LINE.match(line)
        if not m:
            print(f"FAIL: not a candump -L line of a base frame: {line}")
            return 1
        t = int(m.group(1)) + int(m.group(2)) / 1e6
        can_id = int(m.group(3), 16)
        payload = m.group(4)
        remote = payload.startswith("R")
        data = b"" if remote else bytes.fromhex(payload)
        dlc = (int(payload[1:]) if len(payload) > 1 else 0) if remote else len(data)
        frames.append((t, can_id, remote, data, dlc))
    ok = True
    if drops:
        print(f"FAIL: candump dropped frames (its own socket): {drops[:3]}")
        ok = False
    if len(frames) < 2:
        print("FAIL: no frames")
        return 1

    lost = unanswered = gaps = error_frames = worst_free = 0
    worst_um = 0.0
    sim_s = 0.0  # the nodes' own time: ticks run
    for n in range(1, nodes + 1):
        state = json.load(open(f"{state_dir}/node{n}.json"))
        c = state["counters"]
        sent_seen = [f for f in frames if f[1] >> 5 == n and f[1] & 0x1F in NODE_SENDS and not f[2]]
        to_node = [f for f in frames if f[1] >> 5 in (0, n) and not (f[1] & 0x1F in NODE_SENDS and not f[2])]
        lost_out = c["frames_sent"] - len(sent_seen)
        lost_in = len(to_node) - c["frames_received"]
        seqs = [f[3][3] for f in sent_seen if f[1] & 0x1F == HEARTBEAT and len(f[3]) == 4]
        node_gaps = sum(1 for a, b in zip(seqs, seqs[1:]) if b != (a + 1) % 256) + (1 if seqs and seqs[0] != 0 else 0)
        asked = [f[3][0] | f[3][1] << 8 for f in to_node if f[1] & 0x1F == GET_PARAM and not f[2] and len(f[3]) == 2]
        answered = [f[3][0] | f[3][1] << 8 for f in sent_seen if f[1] & 0x1F == PARAM_VALUE and len(f[3]) == 6]
        status_asked = sum(1 for f in to_node if f[1] == (n << 5 | STATUS) and f[2])
        status_sent = sum(1 for f in sent_seen if f[1] & 0x1F == STATUS)
        errors = sum(1 for f in sent_seen if f[1] & 0x1F == ERROR)
        node_unanswered = abs(len(asked) - len(answered)) + (0 if sorted(asked) == sorted(answered) else 1) \
            + abs(status_asked - status_sent)
        x0_m, free_ticks = plant_at_stop.at_stop(state, masses[n - 1], plant_at_stop.DEFAULT_DAMPING_NS_PER_M,
                                                 plant_at_stop.DEFAULT_STIFFNESS_N_PER_M)
        worst_free = max(worst_free, free_ticks)
        x_um = x0_m * 1e6
        err_um = abs(x_um - targets[n - 1])
        worst_um = max(worst_um, err_um)
        line = (f"  node {n:2}: sent {c['frames_sent']} (seen {len(sent_seen)}), received {c['frames_received']} "
                f"(sent to it {len(to_node)}), heartbeats {len(seqs)} (seq gaps {node_gaps}), GetParam "
                f"{len(asked)} / ParamValue {len(answered)}, Status asked {status_asked} / sent {status_sent}, "
                f"Error {errors}, tx dropped {c['tx_dropped']}, rx overruns {c['rx_overruns']}; plant at "
                f"{x_um:.3f} um (target {targets[n - 1]}; at exit {state['plant']['x_m'] * 1e6:.3f} um, "
                f"{free_ticks} ticks after the bridge went off); ticks {state['ticks']['run']} run, "
                f"{state['ticks']['dropped']} dropped")
        print(line)
        bad = lost_out != 0 or lost_in != 0 or node_gaps != 0 or node_unanswered != 0 or errors != 0 or \
            c["tx_dropped"] != 0 or c["rx_overruns"] != 0 or err_um > POSITION_TOLERANCE_UM or \
            state["app"]["fault"] != "none"
        if bad:
            print(f"FAIL: node {n}: {line.strip()}; fault {state['app']['fault']}")
            ok = False
        lost += abs(lost_out) + abs(lost_in) + c["tx_dropped"] + c["rx_overruns"]
        gaps += node_gaps
        sim_s += state["ticks"]["run"] * state["tick_us"] * 1e-6 / nodes
        unanswered += node_unanswered
        error_frames += errors

    bits = [(f[0], frame_bits(f[1], f[2], f[3], f[4])) for f in frames]
    span = frames[-1][0] - frames[0][0]
    total_bits = sum(b for _, b in bits)
    load = 100.0 * total_bits / (span * BITRATE)
    peak_bits, j, window = 0, 0, 0
    for i in range(len(bits)):  # the busiest 100 ms starting at a frame
        while j < len(bits) and bits[j][0] < bits[i][0] + 0.1:
            window += bits[j][1]
            j += 1
        peak_bits = max(peak_bits, window)
        window -= bits[i][1]
    peak = 100.0 * peak_bits / (0.1 * BITRATE)
    print(f"  {len(frames)} frames in {span:.2f} s ({len(frames) / span:.0f} frames/s), {total_bits} bits "
          f"({total_bits / len(frames):.1f} per frame, stuffing included)")
    print(f"figure bus16_frames {len(frames)} frames (limit none)")
    print(f"figure bus16_load_percent {load:.2f} percent (limit none)")
    print(f"figure bus16_load_peak_100ms_percent {peak:.2f} percent (limit none)")
    # The nodes ran slower than the clock (dropped ticks): their periodic frames, per second of
    # their own time (mean ticks run x tick), are what a real bus would carry per second.
    print(f"  the nodes' own time: {sim_s:.2f} s on average (ticks run) in {span:.2f} s of the log")
    print(f"figure bus16_load_node_time_percent {100.0 * total_bits / (sim_s * BITRATE):.2f} percent (limit none)")
    print(f"figure bus16_frames_lost {lost} frames (limit 0)")
    print(f"figure bus16_heartbeat_seq_gaps {gaps} gaps (limit 0)")
    print(f"figure bus16_requests_unanswered {unanswered} requests (limit 0)")
    print(f"figure bus16_error_frames {error_frames} frames (limit 0)")
    print(f"figure bus16_most_free_ticks_at_stop {worst_free} ticks (limit none)")
    print(f"figure bus16_worst_end_error {worst_um:.3f} um (limit {POSITION_TOLERANCE_UM})")
    return 0 if ok and lost == 0 and gaps == 0 and unanswered == 0 and error_frames == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
