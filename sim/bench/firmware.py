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

``--qemu`` measures the Cortex-M0+ build instead (pad_firmware/ports/qemu_mps2/, sim.padqemu):

Q1. Instructions per control tick: QEMU with ``-icount shift=0`` (one instruction per emulated
    ns), so the tick time the firmware measures on its 25 MHz timer (sim_tick_ns, 40 ns steps)
    is the instruction count; median and max of the sampled ticks, with all channels off and
    with all four tracking a setpoint. The tick calls the HAL, and the QEMU port's HAL is the
    plant model's sensor functions (plant_adc_read with its noise, plant_fan_rpm), so the count
    is an upper bound on the core's own work. Plus the stack high-water mark (sim_stack_peak_b) of that
    run against the stack the 4 KiB leave (sim_stack_size_b).
Q2. Flash and static RAM of the STM32G0 board image (padfw-stm32g0.elf, arm-none-eabi-size).
Q3. Modbus RTT of the status block over the emulated UART (QEMU in real time, no -icount) at
    115200, against the same line-rate bound. QEMU's CMSDK UART has no line timing: bytes move
    as fast as the firmware takes them, so the RTT can undercut the bound; the figure measures
    the firmware's and the emulator's turnaround, not the line.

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
from sim.padfw import BUILD_DIR, FIRMWARE_DIR, PadfwSim, build_cmake_targets, build_padfw
from sim.padqemu import CROSS_BUILD_DIR, CROSS_CONFIGURE_ARGS, PadfwQemu, build_padfw_qemu

BAUD = 115200
STATUS_REQUEST_BYTES = 8
FUZZ_LOG_MAX_AGE_S = 24 * 3600
FUZZ_SECONDS_NOW = 10
STM32G0_IMAGE = "padfw-stm32g0.elf"
STM32G0_FLASH_B = 128 * 1024
STM32G0_RAM_B = 36 * 1024
ICOUNT = "shift=0"  # one instruction per emulated ns; the guest sleeps in WFI, so time keeps up
TICK_TIME_SCALE = 10.0  # control ticks every 10 ms of real time
TICK_SAMPLES = 40
TICK_SAMPLE_S = 0.05
TICK_SETTLE_S = 1.0
UNIT = 1


def _cold_cap_faults(hours: float) -> dict:
    build_padfw()
    out = subprocess.run([str(BUILD_DIR / "padfw-bench"), "--hours", str(hours)], capture_output=True, text=True,
                         check=True, timeout=1800)
    return json.loads(out.stdout)


def _client(port: str):
    from pymodbus.client import ModbusSerialClient

    client = ModbusSerialClient(port=port, baudrate=BAUD, timeout=1.0, retries=0)
    if not client.connect():
        raise RuntimeError(f"cannot open {port}")
    return client


def _rtt(sim: PadfwSim, samples: int) -> dict:
    from protocol.regmap import load_register_map

    block = load_register_map().status_block
    with sim:
        client = _client(sim.port)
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
    figures["rtt"] = {"emulated_line": _rtt(PadfwSim(emulate_line=True), rtt_samples),
                      "raw_pty": _rtt(PadfwSim(emulate_line=False), rtt_samples)}
    figures["fuzz"] = _fuzz()
    return figures


def _read(client, regmap, name: str) -> float | int:
    reg = regmap.input(name)
    rr = client.read_input_registers(reg.address, count=reg.words, device_id=UNIT)
    if rr.isError():
        raise RuntimeError(f"reading {name} failed: {rr}")
    return reg.decode(rr.registers)


def _write(client, regmap, name: str, value: float) -> None:
    reg = regmap.holding(name)
    rr = client.write_registers(reg.address, reg.encode(value), device_id=UNIT)
    if rr.isError():
        raise RuntimeError(f"writing {name} = {value} failed: {rr}")


def _tick_samples(client, regmap) -> list[int]:
    """sim_tick_ns, TICK_SAMPLES times TICK_SAMPLE_S apart (several ticks apart at TICK_TIME_SCALE);
    each read also feeds the heartbeat watchdog."""
    samples = []
    for i in range(TICK_SAMPLES):
        _write(client, regmap, "heartbeat", i)
        samples.append(int(_read(client, regmap, "sim_tick_ns")))
        time.sleep(TICK_SAMPLE_S)
    return samples


def _ticks_and_stack() -> dict:
    """Q1: instructions per control tick (ns at -icount shift=0) and the stack high-water mark."""
    from protocol.regmap import load_register_map

    regmap = load_register_map()
    image = build_padfw_qemu()
    result: dict = {"icount": ICOUNT, "time_scale": TICK_TIME_SCALE}
    with PadfwQemu(image=image, icount=ICOUNT, time_scale=TICK_TIME_SCALE) as sim:
        client = _client(sim.port)
        try:
            time.sleep(TICK_SETTLE_S)
            idle = _tick_samples(client, regmap)
            _write(client, regmap, "watchdog_timeout_s", 60.0)
            for ch in range(4):
                _write(client, regmap, f"ch{ch}.mode", regmap.enum_value("mode", "setpoint"))
                _write(client, regmap, f"ch{ch}.setpoint_c", 30.0 if ch % 2 == 0 else 12.0)
                _write(client, regmap, f"ch{ch}.enable", 1)
            time.sleep(TICK_SETTLE_S)
            active = _tick_samples(client, regmap)
            faults = int(_read(client, regmap, "faults"))
            result.update({
                "idle_median": statistics.median(idle), "idle_max": max(idle), "idle_samples": len(idle),
                "active_median": statistics.median(active), "active_max": max(active),
                "active_samples": len(active), "active_faults": regmap.decode_faults(faults),
                "max_since_boot": int(_read(client, regmap, "sim_tick_max_ns")),
                "stack_peak_b": int(_read(client, regmap, "sim_stack_peak_b")),
                "stack_size_b": int(_read(client, regmap, "sim_stack_size_b")),
            })
        finally:
            client.close()
        report = sim.fault_report()
    if report:
        raise RuntimeError(f"padfw-qemu reported a fault: {report}")
    return result


def _stm32g0_size() -> dict:
    """Q2: flash (text + data) and static RAM (data + bss) of the board image."""
    elf = CROSS_BUILD_DIR / STM32G0_IMAGE
    build_cmake_targets(CROSS_BUILD_DIR, CROSS_CONFIGURE_ARGS, [STM32G0_IMAGE], [elf])
    out = subprocess.run(["arm-none-eabi-size", "--format=berkeley", str(elf)], capture_output=True, text=True,
                         check=True, timeout=60)
    text, data, bss = (int(x) for x in out.stdout.splitlines()[1].split()[:3])
    return {"image": str(elf), "flash_b": text + data, "flash_of_b": STM32G0_FLASH_B,
            "ram_b": data + bss, "ram_of_b": STM32G0_RAM_B}


def run_qemu(rtt_samples: int = 50) -> dict:
    image = build_padfw_qemu()
    return {"ticks": _ticks_and_stack(), "stm32g0": _stm32g0_size(),
            "rtt_qemu": _rtt(PadfwQemu(image=image), rtt_samples)}


def _print_qemu_table(f: dict) -> None:
    t, g, r = f["ticks"], f["stm32g0"], f["rtt_qemu"]
    print("pad firmware bench, Cortex-M0+ build on QEMU mps2-an385 (sim.padqemu)")
    print()
    print(f"instructions per control tick (-icount {t['icount']}: 1 instruction = 1 ns; 25 MHz timer, +-40;")
    print("  includes the plant model's sensor functions behind the QEMU port's HAL):")
    print(f"  all channels off       {t['idle_median']:7.0f} median, {t['idle_max']} max ({t['idle_samples']} ticks)")
    print(f"  4 channels on setpoint {t['active_median']:7.0f} median, {t['active_max']} max ({t['active_samples']} ticks"
          f"{', faults ' + ','.join(t['active_faults']) if t['active_faults'] else ''})")
    print(f"  longest since boot     {t['max_since_boot']:7d}")
    print(f"stack high-water mark    {t['stack_peak_b']:7d} B of {t['stack_size_b']} B (the 4 KiB RAM minus .data/.bss)")
    print()
    print(f"STM32G0 board image ({STM32G0_IMAGE}): flash {g['flash_b']} B of {g['flash_of_b'] // 1024} KiB, "
          f"static RAM {g['ram_b']} B of {g['ram_of_b'] // 1024} KiB")
    print()
    print(f"Modbus RTT over the emulated UART, status block ({r['registers']} registers, "
          f"{r['request_bytes']}+{r['reply_bytes']} bytes) at {BAUD}:")
    print(f"  line-rate bound        {r['line_bound_ms']:7.2f} ms")
    print(f"  QEMU UART              {r['median_ms']:7.2f} ms median, {r['p95_ms']:.2f} ms p95 "
          f"(no line timing in QEMU's UART: may undercut the bound)")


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
    parser.add_argument("--qemu", action="store_true",
                        help="measure the Cortex-M0+ build on QEMU instead: instructions per control tick, "
                             "stack high-water mark, STM32G0 image size, Modbus RTT over the emulated UART")
    args = parser.parse_args(argv)
    with clikit.JsonOutput(args.json) as out:
        return _main_body(args, out)


def _main_body(args: argparse.Namespace, out: clikit.JsonOutput) -> int:
    if args.qemu:
        figures = run_qemu(rtt_samples=args.rtt_samples)
        _print_qemu_table(figures)
        out.emit(figures)
        t = figures["ticks"]
        return 0 if t["stack_peak_b"] < t["stack_size_b"] and not t["active_faults"] else 1
    figures = run(hours=args.hours, rtt_samples=args.rtt_samples)
    _print_table(figures)
    out.emit(figures)
    ok = (figures["cap"]["violations"] == 0 and figures["cap"]["max_measured_total_w"] <= 10.0
          and figures["fuzz"].get("crashes") in (0, None))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
