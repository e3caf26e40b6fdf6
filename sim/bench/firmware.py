"""``tland bench firmware``: the pad firmware's figures.

1. Cold start (padfw-bench, lockstep on the plant model): 20 C ambient, all four markers to
   +10 K contrast; time until every true face is within 0.25 K of its target, against the
   physical lower bound at 10 W, and the overshoot after. The bound is computed on the same
   plant with ideal sensing and an ideal source per channel holding constant electrical power,
   split so that all four markers reach the threshold together with exactly 10.0 W in total
   (nested bisections; see ports/host/padfw_bench.c).
2. Power cap: maximum measured (firmware) and true (plant) total electrical power over >= 1
   simulated hour of random commands (limits, setpoints, modes, polarities, priorities,
   reference and ambient); violations = ticks whose measured total exceeded the limit.
3. Fault reaction per injected fault, in control ticks (100 ms), from injection (or, for the
   watchdog, from the timeout's expiry) until the bit is latched and the outputs are zero.
4. Modbus RTT for the full status block (one FC 04 request of 80 registers) at 115200 baud
   over padfw-sim's pty with line-rate emulation, against the line-rate bound
   (request 8 + reply 165 bytes) x 10 bits / 115200 baud; plus the raw pty RTT.
5. Fuzzing: executions and crashes from build/fw/fuzz.log when it is less than a day old
   (`make firmware-fuzz` writes it), else a 10 s run of fuzz_modbus now.

With ``--json`` stdout is one JSON object (the table goes to stderr).
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import time

from protocol import clikit
from sim.padfw import BUILD_DIR, FIRMWARE_DIR, PadfwSim, build_padfw

BAUD = 115200
STATUS_REQUEST_BYTES = 8
FUZZ_LOG_MAX_AGE_S = 24 * 3600
FUZZ_SECONDS_NOW = 10


def _cold_cap_faults(hours: float) -> dict:
    build_padfw()
    out = subprocess.run([str(BUILD_DIR / "padfw-bench"), "--hours", str(hours)], capture_output=True, text=True,
                         check=True, timeout=1800)
    return json.loads(out.stdout)


def _rtt(emulate_line: bool, samples: int) -> dict:
    from pymodbus.client import ModbusSerialClient

    from protocol.regmap import load_register_map

    block = load_register_map().status_block
    with PadfwSim(emulate_line=emulate_line) as sim:
        client = ModbusSerialClient(port=sim.port, baudrate=BAUD, timeout=1.0, retries=0)
        client.connect()
        times = []
        for _ in range(samples + 3):
            t0 = time.perf_counter()
            rr = client.read_input_registers(block.start, count=block.length, device_id=1)
            dt = time.perf_counter() - t0
            if rr.isError():
                raise RuntimeError(f"status read failed: {rr}")
            times.append(dt)
        client.close()
    times = sorted(times[3:])  # the first reads warm up pyserial/pymodbus
    reply_bytes = 5 + 2 * block.length
    return {
        "registers": block.length,
        "request_bytes": STATUS_REQUEST_BYTES,
        "reply_bytes": reply_bytes,
        "line_bound_ms": (STATUS_REQUEST_BYTES + reply_bytes) * 10 / BAUD * 1000,
        "median_ms": statistics.median(times) * 1000,
        "p95_ms": times[int(0.95 * (len(times) - 1))] * 1000,
        "samples": len(times),
    }


def _parse_fuzz_log(text: str) -> dict:
    execs = re.findall(r"stat::number_of_executed_units:\s*(\d+)", text)
    crashes = len(re.findall(r"==\d+==ERROR|deadly signal|Test unit written to", text))
    seconds = re.findall(r"stat::total_time_s?:?\s*(\d+)", text)
    return {"execs": int(execs[-1]) if execs else None, "crashes": crashes,
            "seconds": int(seconds[-1]) if seconds else None}


def _fuzz() -> dict:
    log = BUILD_DIR / "fuzz.log"
    if log.exists() and time.time() - log.stat().st_mtime < FUZZ_LOG_MAX_AGE_S:
        result = _parse_fuzz_log(log.read_text(errors="replace"))
        result["source"] = f"{log} ({time.strftime('%Y-%m-%d %H:%M', time.localtime(log.stat().st_mtime))})"
        return result
    fuzzer = BUILD_DIR / "fuzz_modbus"
    if not fuzzer.exists():
        return {"execs": None, "crashes": None, "source": "no fuzz_modbus (needs clang)"}
    corpus = BUILD_DIR / "fuzz-corpus"
    corpus.mkdir(exist_ok=True)
    seeds = FIRMWARE_DIR / "tests" / "fuzz_seeds"
    proc = subprocess.run([str(fuzzer), f"-max_total_time={FUZZ_SECONDS_NOW}", "-print_final_stats=1",
                           f"-artifact_prefix={BUILD_DIR}/", str(corpus), str(seeds)],
                          capture_output=True, text=True, timeout=FUZZ_SECONDS_NOW + 120)
    result = _parse_fuzz_log(proc.stderr + proc.stdout)
    result["seconds"] = FUZZ_SECONDS_NOW
    result["source"] = f"ran now for {FUZZ_SECONDS_NOW} s"
    return result


def run(hours: float = 1.0, rtt_samples: int = 50) -> dict:
    figures = _cold_cap_faults(hours)
    figures["rtt"] = {"emulated_line": _rtt(True, rtt_samples), "raw_pty": _rtt(False, rtt_samples)}
    figures["fuzz"] = _fuzz()
    return figures


def _print_table(f: dict) -> None:
    cs, cap, rtt, fz = f["cold_start"], f["cap"], f["rtt"], f["fuzz"]
    print("pad firmware bench (padfw-bench lockstep on the plant model; padfw-sim over a pty)")
    print()
    print(f"cold start, {cs['ambient_c']:.0f} C ambient, +{cs['contrast_k']:.0f} K on all 4 markers "
          f"(within {cs['band_k']} K):")
    print(f"  time                   {cs['time_s']:7.1f} s   (per marker: " +
          ", ".join(f"{t:.1f}" for t in cs["per_channel_s"]) + " s)")
    print(f"  physical bound @ 10 W  {cs['bound_s']:7.1f} s   (ideal constant split " +
          ", ".join(f"{w:.2f}" for w in cs["bound_split_w"]) + " W, all finish together)")
    print(f"  ratio                  {cs['ratio']:7.3f}     (target <= 1.3)")
    print(f"  overshoot              {cs['overshoot_k']:7.3f} K   (target <= 1 K)")
    print(f"  max power / holding    {cs['max_power_w']:7.3f} W / {cs['holding_power_w']:.3f} W")
    print()
    print(f"power cap, {cap['sim_hours']:.1f} simulated h, {cap['commands']} random commands, {cap['ticks']} ticks:")
    print(f"  max measured total     {cap['max_measured_total_w']:7.3f} W   (limit 10.0 W; violations {cap['violations']})")
    print(f"  max true total         {cap['max_true_total_w']:7.3f} W   (max true - limit in force {cap['max_true_minus_limit_w']:+.3f} W)")
    print()
    print("fault reaction (control ticks of 100 ms, until bit latched and outputs zero):")
    for x in f["faults"]:
        note = " (from timeout expiry)" if x["fault"] == "heartbeat_lost" else ""
        print(f"  {x['fault']:22s} {x['reaction_ticks']:5d}{note}")
    print()
    e, r = rtt["emulated_line"], rtt["raw_pty"]
    print(f"Modbus RTT, status block ({e['registers']} registers, {e['request_bytes']}+{e['reply_bytes']} bytes) at {BAUD}:")
    print(f"  line-rate bound        {e['line_bound_ms']:7.2f} ms")
    print(f"  emulated line          {e['median_ms']:7.2f} ms median, {e['p95_ms']:.2f} ms p95 "
          f"(bound + t3.5 1.75 ms + host overhead)")
    print(f"  raw pty (no baud)      {r['median_ms']:7.2f} ms median, {r['p95_ms']:.2f} ms p95")
    print()
    print(f"fuzzing: {fz.get('execs')} executions, {fz.get('crashes')} crashes ({fz.get('source')})")


def main(argv: list[str] | None = None) -> int:
    parser = clikit.parser("tland bench firmware", __doc__.split("\n\n")[0])
    clikit.add_json(parser, "the figures")
    parser.add_argument("--hours", type=clikit.positive_float, default=1.0, metavar="H",
                        help="simulated hours of random commands")
    parser.add_argument("--rtt-samples", type=clikit.positive_int, default=50, metavar="N",
                        help="status reads per RTT figure")
    args = parser.parse_args(argv)
    with clikit.JsonOutput(args.json) as out:
        return _main_body(args, out)


def _main_body(args: argparse.Namespace, out: clikit.JsonOutput) -> int:
    figures = run(hours=args.hours, rtt_samples=args.rtt_samples)
    _print_table(figures)
    out.emit(figures)
    ok = (figures["cap"]["violations"] == 0 and figures["cap"]["max_measured_total_w"] <= 10.0
          and figures["fuzz"].get("crashes") in (0, None))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
