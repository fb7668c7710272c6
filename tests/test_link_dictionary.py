"""The dictionary and record assembly: records survive the trip exactly, broken records never get out."""

import random

import can
import pytest

from fsw_link import DEFAULT_DBC, ClockSync, Dictionary, DictionaryError, LinkStats, Record


@pytest.fixture(scope="module")
def dictionary():
    return Dictionary.load()


def assemble(dictionary, frames, stats=None):
    assembler = dictionary.assembler(stats or LinkStats())
    return [r for f in frames if (r := assembler.push(f, 1.0)) is not None], assembler.stats


def test_dictionary_covers_telemetry_commands_and_every_sensor_injection(dictionary):
    assert set(dictionary.telemetry) >= {"TLM_STATUS", "TLM_SENSORS", "TLM_ESTIMATE", "TLM_CONTROL"}
    assert set(dictionary.commands) == {"CMD_GROUND", "CMD_PPU", "INJ_SUN", "INJ_GYRO", "INJ_MAG"}
    sensors = dictionary.signals("TLM_SENSORS")
    assert [f"sunsensor_raw_{i}" for i in range(6)] + [f"gy_gyro_out_{i}" for i in range(6)] == sensors[:12]
    # the thesis's ground command row: time, command number, int arg, 4 double args (A.7)
    row = {"ground_cmd_time", "ground_cmd_num", "ground_cmd_intarg"} | {f"ground_cmd_dubarg{i}" for i in (1, 2, 3, 4)}
    assert row == set(dictionary.signals("CMD_GROUND"))


def test_every_record_round_trips_exactly_through_frames(dictionary):
    rng = random.Random(5)
    for name in dictionary.specs:
        for seq in (0, 1, 255):
            values = dictionary.sample(name, rng)
            frames = dictionary.encode(name, values, seq)
            assert len(frames) == dictionary.spec(name).frames
            assert all(len(f.data) <= 8 for f in frames)
            records, stats = assemble(dictionary, frames)
            assert [(r.name, r.seq, r.values) for r in records] == [(name, seq, values)]


def test_physical_values_survive_within_half_a_step(dictionary):
    q = [0.1, -0.2, 0.3, (1 - 0.14) ** 0.5]
    values = {**{f"att_quat_{i}": q[i] for i in range(4)}, "body_rates_0": 0.0, "body_rates_1": 0.0,
              "body_rates_2": 0.01745, "Q_kf_trace": 1.25e-3}
    [record], _ = assemble(dictionary, dictionary.encode(Record("TLM_ESTIMATE", values, seq=9)))
    assert record.seq == 9
    assert record.array("att_quat") == pytest.approx(q, abs=0.5 / 32767)
    assert record.values["body_rates_2"] == pytest.approx(0.01745, abs=0.75e-5)
    assert record.values["Q_kf_trace"] == pytest.approx(1.25e-3, rel=1e-7)


def test_encode_names_missing_non_finite_and_out_of_range_signals(dictionary):
    values = dictionary.sample("INJ_SUN", random.Random(1))
    with pytest.raises(DictionaryError, match="INJ_SUN lacks signals: face"):
        dictionary.encode("INJ_SUN", {k: v for k, v in values.items() if k != "face"})
    with pytest.raises(DictionaryError, match="INJ_SUN"):
        dictionary.encode("INJ_SUN", {**values, "face": 9})
    for bad in (float("nan"), float("inf"), "41"):
        with pytest.raises(DictionaryError, match="signal sunsensor_raw must be a finite number"):
            dictionary.encode("INJ_SUN", {**values, "sunsensor_raw": bad})
    with pytest.raises(DictionaryError, match="no record 'NOPE'"):
        dictionary.encode("NOPE", {})


def test_encode_accepts_exactly_what_cantools_strict_check_accepts(dictionary):
    """The encoder checks each signal's range itself (cantools' strict check costs twice the encode): at every
    signal's limits and one step beyond, and at a named raw value, it agrees with cantools' strict encode, and the
    bytes are the same."""
    import cantools

    rng = random.Random(3)
    tried = 0
    for name, spec in dictionary.specs.items():
        base = dictionary.sample(name, rng)
        for sig in spec.message.signals:
            if sig.name not in base or sig.minimum is None:
                continue
            step = abs(sig.scale) if not sig.is_float else abs(sig.maximum) * 1e-3 + 1e-3
            for value in (sig.minimum, sig.maximum, sig.minimum - step, sig.maximum + step,
                          *(sig.conversion.raw_to_scaled(raw, False) for raw in (sig.conversion.choices or {}))):
                values = {**base, sig.name: value}
                frame = next(i for i, names in enumerate(spec.frame_signals) if sig.name in names)
                data = spec.frame_data(frame, values, 1)
                try:
                    want = spec.message.encode(data, strict=True, padding=True)
                except (cantools.database.EncodeError, ValueError):
                    want = None
                try:
                    got = dictionary.encode(name, values, 1)[frame].data
                except DictionaryError as exc:
                    assert want is None, f"{name}.{sig.name} = {value!r} refused: {exc}"
                    assert sig.name in str(exc)
                else:
                    assert want is not None, f"{name}.{sig.name} = {value!r} accepted beyond cantools' range"
                    assert bytes(got) == bytes(want)
                tried += 1
    assert tried > 400


def test_frames_out_of_order_or_mixed_between_records_never_make_a_record(dictionary):
    rng = random.Random(2)
    a = dictionary.encode("TLM_SENSORS", dictionary.sample("TLM_SENSORS", rng), 1)
    b = dictionary.encode("TLM_SENSORS", dictionary.sample("TLM_SENSORS", rng), 2)
    records, stats = assemble(dictionary, [a[0], a[2], a[1], a[3], a[4]])  # swapped: abandoned at a[2]
    assert records == [] and stats.out_of_sequence >= 1
    records, stats = assemble(dictionary, [a[0], a[1], b[2], b[3], b[4]])  # two halves of two records
    assert records == [] and stats.out_of_sequence == 3  # b[2] breaks a, b[3] and b[4] continue nothing
    records, stats = assemble(dictionary, a[:3] + b)  # a is cut short by b's frame 0: b still complete
    assert [r.seq for r in records] == [2] and stats.out_of_sequence == 1


def test_seq_gaps_counted_as_skipped_records(dictionary):
    rng = random.Random(3)
    frames = [f for seq in (4, 5, 9, 10) for f in dictionary.encode("INJ_MAG", dictionary.sample("INJ_MAG", rng), seq)]
    records, stats = assemble(dictionary, frames)
    assert [r.seq for r in records] == [4, 5, 9, 10]
    assert stats.records_skipped == 3


def test_unknown_ids_wrong_lengths_and_out_of_range_values_are_counted_not_published(dictionary):
    good = dictionary.encode("TLM_ESTIMATE", dictionary.sample("TLM_ESTIMATE", random.Random(4)), 0)
    bad_q = bytearray(good[0].data)
    bad_q[2:4] = (-32768).to_bytes(2, "little", signed=True)  # att_quat_0 = -1.00003: not a unit quaternion part
    frames = [can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False),
              can.Message(arbitration_id=good[0].arbitration_id, data=bytes(7), is_extended_id=False),
              can.Message(arbitration_id=good[0].arbitration_id, data=bytes(bad_q), is_extended_id=False),
              *good[1:], *good]
    records, stats = assemble(dictionary, frames)
    assert len(records) == 1
    assert (stats.unknown_ids, stats.malformed_lengths, stats.out_of_range) == (1, 1, 1)


def test_dictionary_convention_errors_name_the_file_and_the_message(tmp_path):
    text = DEFAULT_DBC.read_text().replace(" SG_ seq : 0|8@1+ (1,0) [0|255] \"\" EM\n SG_ face", " SG_ face", 1)
    broken = tmp_path / "broken.dbc"
    broken.write_text(text)
    with pytest.raises(DictionaryError, match=r"broken\.dbc: message INJ_SUN: needs a plain 8-bit signal 'seq'"):
        Dictionary.load(broken)
    with pytest.raises(DictionaryError, match="missing.dbc"):
        Dictionary.load(tmp_path / "missing.dbc")


def test_clock_sync_recovers_offset_and_drift_through_latency_jitter():
    rng = random.Random(6)
    sync = ClockSync()
    drift, offset = 50e-6, 1234.5
    for k in range(2000):
        fsw_time = 0.5 * k
        sync.update(fsw_time, offset + (1 + drift) * fsw_time + 0.002 + rng.uniform(0, 0.002))
    assert sync.drift == pytest.approx(drift, abs=5e-6)
    assert sync.offset == pytest.approx(offset + drift * 999.5 + 0.003, abs=0.5e-3)
    assert sync.to_testbed(1000.0) == pytest.approx(offset + (1 + drift) * 1000.0 + 0.003, abs=0.5e-3)
    sync.update(3.0, 10.0)  # EM rebooted: its clock went back
    assert sync.resets == 1 and sync.offset == pytest.approx(7.0)


def test_numpy_scalars_encode_like_python_numbers(dictionary):
    np = pytest.importorskip("numpy")
    values = {"face": np.int64(2), "active": np.uint8(1), "sunsensor_raw": np.float32(3.5)}
    [record], _ = assemble(dictionary, dictionary.encode("INJ_SUN", values))
    assert record.values == {"face": 2, "active": 1, "sunsensor_raw": 3.5}
