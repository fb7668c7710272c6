"""The EM's side of the link in C, generated from the DBC at build time so the dictionary stays the one source.

cantools' C generator writes the pack/unpack code of every message (`<db>.h`, `<db>.c`); this module adds the
record table the hand-written record layer walks (`tsat_link_dict.h`, `tsat_link_dict.c`: id, length, frame
count, direction, and adapters to the generated functions) and copies the hand-written C beside them
(`c/tsat_link_framing.*`: COBS + CRC-16/CCITT-FALSE + 0x00, `c/tsat_link.*`: seq, frame order, range checks).
Nothing generated is committed: `python -m fsw_link.c_source OUT_DIR` writes it for a firmware build, the tests
build it fresh.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from cantools.database.can.c_source import CodeGenMessage, camel_to_snake_case, generate

from fsw_link.dictionary import FRAME, SEQ, Dictionary, DictionaryError

C_DIR = Path(__file__).with_name("c")
HAND_WRITTEN = ("tsat_link_framing.h", "tsat_link_framing.c", "tsat_link.h", "tsat_link.c")
LINK_SOURCES = ("tsat_link_framing.c", "tsat_link.c", "tsat_link_dict.c")
CFLAGS = ("-std=c11", "-O2", "-Wall", "-Wextra", "-Werror")


class BuildError(RuntimeError):
    """The C compiler is missing or refused the sources; the message carries its output."""


def generate_sources(out_dir: str | Path, dictionary: Dictionary | None = None) -> list[Path]:
    """Write the generated and hand-written C of the link into `out_dir`; returns the .c files to compile."""
    dictionary = dictionary if dictionary is not None else Dictionary.load()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = camel_to_snake_case(dictionary.path.stem)
    header, source, _, _ = generate(dictionary.db, name, f"{name}.h", f"{name}.c", f"{name}_fuzzer.c",
                                    use_round=True)  # round to the nearest raw step, as cantools' Python encode
    (out / f"{name}.h").write_text(header)
    (out / f"{name}.c").write_text(source)
    dict_header, dict_source = _record_table(dictionary, name)
    (out / "tsat_link_dict.h").write_text(dict_header)
    (out / "tsat_link_dict.c").write_text(dict_source)
    for file in HAND_WRITTEN:
        shutil.copyfile(C_DIR / file, out / file)
    return [out / f"{name}.c", *(out / f for f in LINK_SOURCES)]


def build(out_dir: str | Path, program: str | Path, dictionary: Dictionary | None = None,
          cc: str = "gcc") -> Path:
    """Generate the link's C into `out_dir` and compile it with `program` (a C file with main) to an executable."""
    sources = generate_sources(out_dir, dictionary)
    exe = Path(out_dir) / Path(program).stem
    command = [cc, *CFLAGS, "-I", str(out_dir), "-o", str(exe), str(program), *map(str, sources), "-lm"]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BuildError(f"{cc}: {exc} (bash .ci/setup installs gcc)") from exc
    if done.returncode != 0:
        raise BuildError(f"{' '.join(command)}:\n{done.stderr}")
    return exe


def _record_table(dictionary: Dictionary, db_name: str) -> tuple[str, str]:
    """tsat_link_dict.h (record indices) and tsat_link_dict.c (the table of tsat_link.h) for this DBC."""
    specs = list(dictionary.specs.values())
    enum = "\n".join(f"    TSAT_LINK_{spec.name.upper()} = {i}," for i, spec in enumerate(specs))
    header = (f"/* Generated from {dictionary.path.name} by fsw_link/c_source.py: do not edit. */\n"
              "#ifndef TSAT_LINK_DICT_H\n#define TSAT_LINK_DICT_H\n\n"
              f"#include \"{db_name}.h\"\n\n"
              f"#define TSAT_LINK_MESSAGE_COUNT {len(specs)}u\n\n"
              f"enum tsat_link_message_index {{\n{enum}\n}};\n\n#endif\n")
    parts = [f"/* Generated from {dictionary.path.name} by fsw_link/c_source.py: do not edit. */\n"
             "#include \"tsat_link.h\"\n"]
    rows = []
    for spec in specs:
        cg = CodeGenMessage(spec.message)
        m = f"{db_name}_{cg.snake_name}"
        struct, multiplexed = f"struct {m}_t", spec.frames > 1
        frame_of = {s: i for i, names in enumerate(spec.frame_signals) for s in names}
        signals = [s for s in cg.cg_signals if s.signal.name not in (SEQ, FRAME)]
        checks = " &&\n        ".join(f"{m}_{s.snake_name}_is_in_range(r->{s.snake_name})" for s in signals) or "true"
        parts.append(
            f"\nstatic {struct} received_{cg.snake_name};\n\n"
            f"static int pack_{cg.snake_name}(uint8_t *data, void *record, uint8_t seq, uint8_t frame)\n{{\n"
            f"    {struct} *r = record;\n    r->seq = seq;\n"
            + ("    r->frame = frame;\n" if multiplexed else "    (void)frame;\n")
            + f"    return {m}_pack(data, r, {m.upper()}_LENGTH);\n}}\n\n"
            f"static void unpack_{cg.snake_name}(void *record, const uint8_t *data, uint8_t *seq, uint8_t *frame)\n{{\n"
            f"    {struct} *r = record;\n    (void){m}_unpack(r, data, {m.upper()}_LENGTH);\n    *seq = r->seq;\n"
            + ("    *frame = r->frame;\n" if multiplexed else "    *frame = 0;\n") + "}\n\n"
            f"static bool in_range_{cg.snake_name}(const void *record)\n{{\n"
            f"    const {struct} *r = record;\n    (void)r;\n    return {checks};\n}}\n")
        entries = []
        for s in signals:
            f = f"{cg.snake_name}_{s.snake_name}"
            parts.append(
                f"\nstatic double get_{f}(const void *record)\n{{\n"
                f"    return {m}_{s.snake_name}_decode(((const {struct} *)record)->{s.snake_name});\n}}\n\n"
                f"static void set_{f}(void *record, double value)\n{{\n"
                f"    (({struct} *)record)->{s.snake_name} = {m}_{s.snake_name}_encode(value);\n}}\n")
            entries.append(f"    {{\"{s.signal.name}\", {frame_of[s.signal.name]}, {float(s.signal.minimum)!r}, "
                           f"{float(s.signal.maximum)!r}, get_{f}, set_{f}}},")
        parts.append(f"\nstatic const struct tsat_link_signal signals_{cg.snake_name}[] = {{\n"
                     + "\n".join(entries) + "\n};\n")
        rows.append(f"    {{\"{spec.name}\", {m.upper()}_FRAME_ID, {str(spec.message.is_extended_frame).lower()}, "
                    f"{m.upper()}_LENGTH, {spec.frames}, {str(spec.is_telemetry).lower()}, sizeof({struct}), "
                    f"&received_{cg.snake_name}, pack_{cg.snake_name}, unpack_{cg.snake_name}, "
                    f"in_range_{cg.snake_name}, signals_{cg.snake_name}, {len(signals)}}},")
    parts.append("\nconst struct tsat_link_message tsat_link_messages[TSAT_LINK_MESSAGE_COUNT] = {\n"
                 + "\n".join(rows) + "\n};\n")
    return header, "".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fsw_link.c_source",
                                     description="Write the EM side of the link in C (generated from the DBC).")
    parser.add_argument("out_dir", type=Path, help="where to write the .c and .h files")
    parser.add_argument("--dbc", type=Path, help="link dictionary (default fsw_link/tsat.dbc)")
    args = parser.parse_args(argv)
    try:
        sources = generate_sources(args.out_dir, Dictionary.load(args.dbc))
    except (DictionaryError, OSError) as exc:
        print(f"fsw_link.c_source: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out_dir}: compile {' '.join(p.name for p in sources)} with -I {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
