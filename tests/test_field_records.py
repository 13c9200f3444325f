"""Placed, undecoded frames (``records()``): a message's header read from its first bytes is
the header ``rosbags`` deserialises, in ROS 1 and in CDR of either byte order; placing a bag's
or a folder's frames decodes no pixel; and a record decoded after its bag is closed is, byte
for byte, the frame iterating the source gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reefscout.field import BagSource, write_bag
from reefscout.field.navcsv import NavFolderSource, write_nav_folder
from reefscout.field.ros_images import header_of


def _typestores():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC), get_typestore(Stores.ROS2_HUMBLE)


@settings(max_examples=60, deadline=None)
@given(sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 999_999_999),
       frame_id=st.text(st.characters(blacklist_characters="\x00",
                                      blacklist_categories=("Cs",)), max_size=24),
       payload=st.binary(max_size=64))
def test_the_header_read_from_the_bytes_is_the_deserialised_one(sec, nsec, frame_id, payload):
    ros1, ros2 = _typestores()
    name = "sensor_msgs/msg/CompressedImage"
    for ts, cdr, little in ((ros1, False, True), (ros2, True, True), (ros2, True, False)):
        T = ts.types
        msg = T[name](header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id,
            **({"seq": 0} if not cdr else {})), format="jpeg",
            data=np.frombuffer(payload, np.uint8))
        raw = ts.serialize_cdr(msg, name, little_endian=little) if cdr \
            else ts.serialize_ros1(msg, name)
        back = ts.deserialize_cdr(raw, name) if cdr else ts.deserialize_ros1(raw, name)
        want = float(back.header.stamp.sec) + 1e-9 * float(back.header.stamp.nanosec)
        assert header_of(raw, cdr) == (want, back.header.frame_id)
        with pytest.raises(ValueError, match="header"):
            header_of(raw[:12], cdr)


def _no_decoding(monkeypatch):
    """Make every pixel decoder of the readers fail: placing must not call one."""
    import reefscout.field.bags as bags
    import reefscout.field.navcsv as navcsv

    def boom(*a, **k):
        raise AssertionError("a pixel was decoded while placing frames")

    for mod, names in ((bags, ("decode_image", "decode_depth", "decode_compressed")),
                       (navcsv, ("load_image", "load_range"))):
        for n in names:
            monkeypatch.setattr(mod, n, boom)


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap", "folder"])
def test_records_place_every_frame_without_decoding_and_decode_to_the_frames(
        tmp_path, survey, fmt, monkeypatch):
    if fmt == "folder":
        path = write_nav_folder(survey, tmp_path / "dive")
        src = NavFolderSource(path / "images", path / "nav.csv", ranges=path / "ranges",
                              hfov_deg=60.0)
    else:
        path = write_bag(survey, tmp_path / ("s.bag" if fmt == "ros1" else "s"), format=fmt,
                         depth_kind="range")
        src = BagSource(path, depth_kind="range")
    frames = list(src)
    assert len(frames) == len(survey)
    with monkeypatch.context() as m:
        _no_decoding(m)
        recs = list(src.records())  # the reader is closed when this returns
    assert src.report.frames == len(recs) == len(frames) and not src.report.skipped
    for rec, f in zip(recs, frames, strict=True):
        assert rec.timestamp_s == f.timestamp_s
        np.testing.assert_array_equal(rec.pose.as_matrix(), f.pose.as_matrix())
        # a bag's CameraInfo gives them when placed; the folder's hfov pinhole needs the image
        assert rec.intrinsics == (None if fmt == "folder" else f.intrinsics)
        g = rec.frame()
        for a in ("image", "range_m", "valid"):
            assert np.array_equal(getattr(g, a), getattr(f, a)), a
        assert g.intrinsics == f.intrinsics and g.timestamp_s == f.timestamp_s


def test_an_image_message_that_cannot_be_deserialised_is_counted_and_skipped(
        tmp_path, survey):
    """The third image's payload is cut after its header: the header places it, decoding it
    fails, and the frames iterated skip it and count it (the others are all there)."""
    from rosbags.rosbag1 import Reader, Writer

    good = write_bag(survey, tmp_path / "s.bag", format="ros1")
    bad = tmp_path / "cut.bag"
    n = 0
    with Reader(good) as r, Writer(bad) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                        md5sum=c.digest) for c in r.connections}
        for c, t, raw in r.messages():
            if c.topic == "/camera/image":
                n += 1
                if n == 3:
                    raw = raw[:40]
            w.write(conns[c.id], t, raw)
    src = BagSource(bad)
    assert len(list(src.records())) == len(survey)
    got = list(src)
    assert len(got) == len(survey) - 1 and src.report.frames == len(got)
    assert src.report.skipped == {"undecodable messages": 1}
    assert any("/camera/image" in note for note in src.report.notes)


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap", "ros2-db3", "ros2-mcap-zstd"])
def test_a_record_of_a_bag_that_shrank_since_it_was_placed_says_so(tmp_path, survey, fmt):
    """A record read directly keeps where its messages lie, not their bytes: decoding it after
    the bag was cut short is a clear error naming the bag, not a traceback from the reader."""
    from reefscout.errors import CorruptFileError

    bag = write_bag(survey, tmp_path / ("s.bag" if fmt == "ros1" else "s"),
                    format=fmt.removesuffix("-zstd"))
    if fmt.endswith("-zstd"):
        bag = _rechunked(bag, tmp_path / "z", "zstd", 60_000)
    recs = list(BagSource(bag).records())
    recs[0].frame()
    path = bag if fmt == "ros1" else next(p for p in bag.iterdir() if p.suffix != ".yaml")
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size // 2)
    with pytest.raises(CorruptFileError, match="could not be read"):
        recs[-1].frame()


def _rechunked(bag, out, codec: str, chunk_size: int):
    """The ROS 2 MCAP bag folder ``bag`` copied to ``out`` with its records re-chunked by the
    ``mcap`` library: ``codec`` ("zstd", "lz4") chunks of ~``chunk_size`` bytes."""
    import shutil

    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    shutil.copytree(bag, out)
    src = next(bag.glob("*.mcap"))
    with open(src, "rb") as f, open(out / src.name, "wb") as g:
        r = make_reader(f)
        head, summary = r.get_header(), r.get_summary()
        w = Writer(g, chunk_size=chunk_size, compression=CompressionType[codec.upper()])
        w.start(head.profile, head.library)
        for sid, sc in summary.schemas.items():
            assert w.register_schema(sc.name, sc.encoding, sc.data) == sid
        for cid, ch in summary.channels.items():
            assert w.register_channel(ch.topic, ch.message_encoding, ch.schema_id,
                                      ch.metadata) == cid
        for _, ch, m in r.iter_messages(log_time_order=False):
            w.add_message(ch.id, m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    return out


def _copied_ros2(bag, out, *, storage: str = "sqlite3", compression: str | None = None,
                 part: slice = slice(None)):
    """The messages ``part`` of the ROS 2 bag ``bag`` written by rosbags to a new bag ``out``
    in ``storage`` ("sqlite3", "mcap"), zstd-compressed per ``compression`` ("message":
    each message on its own; "file": the whole storage file), or not."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer

    with Reader(bag) as r:
        w = Writer(out, version=9, storage_plugin=StoragePlugin[storage.upper()])
        if compression:
            w.set_compression(CompressionMode[compression.upper()], CompressionFormat.ZSTD)
        with w:
            conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=None,
                                            msgdef=c.msgdef.data, rihs01=c.digest)
                     for c in r.connections}
            for c, t, raw in list(r.messages())[part]:
                w.write(conns[c.id], t, raw)
    return out


def _copied_ros1(bag, out, *, codec: str | None = None, part: slice = slice(None)):
    """The messages ``part`` of the ROS 1 bag ``bag`` written by rosbags to ``out``, its
    chunks ``codec``-compressed ("bz2", "lz4") or not."""
    from rosbags.rosbag1 import Reader, Writer

    w = Writer(out)
    if codec:
        w.set_compression(Writer.CompressionFormat[codec.upper()])
    with Reader(bag) as r, w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                        md5sum=c.digest) for c in r.connections}
        for c, t, raw in list(r.messages())[part]:
            w.write(conns[c.id], t, raw)
    return out


@pytest.mark.parametrize("fmt, direct", [
    ("ros1", True), ("ros1-bz2", True), ("ros1-lz4", True), ("ros2-mcap", True),
    ("ros2-db3", True), ("ros2-mcap-zstd", True), ("ros2-mcap-lz4", True),
    ("ros2-db3-message", True), ("ros2-mcap-message", True)])
def test_reading_messages_directly_is_rosbags_own_reading(tmp_path, survey, fmt, direct):
    """ROS 1 and MCAP chunks, uncompressed or compressed, are read message by message
    (bag_direct), ROS 2 SQLite rows by their ids, and messages compressed one by one
    (rosbag2's per-message zstd) decompressed one by one; the messages of any set of topics
    are rosbags' own, in its order."""
    from rosbags.highlevel import AnyReader

    from reefscout.field import bag_direct

    base = next(b for b in ("ros1", "ros2-mcap", "ros2-db3") if fmt.startswith(b))
    codec = fmt[len(base) + 1:]  # "", bz2, lz4, zstd, message
    bag = write_bag(survey, tmp_path / ("s.bag" if base == "ros1" else "s"), format=base)
    if base == "ros2-mcap" and codec in ("zstd", "lz4"):  # compressed chunks of a few each
        bag = _rechunked(bag, tmp_path / "z", codec, 60_000)
    if codec == "message":
        bag = _copied_ros2(bag, tmp_path / "z", compression="message",
                           storage="mcap" if base == "ros2-mcap" else "sqlite3")
    if base == "ros1" and codec:
        bag = _copied_ros1(bag, tmp_path / "z.bag", codec=codec)
    with AnyReader([bag]) as reader:
        assert (bag_direct._plan(reader) is not None) == direct
        said = bag_direct.describe(reader)  # what `survey info` says of it
        assert said.endswith("; read directly") == direct and (codec or "uncompressed") in said
        topics = sorted({c.topic for c in reader.connections})
        for chosen in ([topics[0]], topics[1:3], topics):
            conns = [c for c in reader.connections if c.topic in chosen]
            want = [(c.topic, t, bytes(d)) for c, t, d in reader.messages(connections=conns)]
            got = [(c.topic, t, bytes(d)) for c, t, d in bag_direct.messages(reader, conns)]
            assert got == want and len(got) > 0
            # lazily: the same messages, of which only a head is held on a direct path
            lazy = list(bag_direct.messages(reader, conns, lazy=True))
            assert [(c.topic, t, bytes(p.read())) for c, t, p in lazy] == want
            for (_, _, d), (_, _, p) in zip(want, lazy, strict=True):
                n = min(len(d), bag_direct.HEAD_BYTES)
                assert p.head == d[:n] and p.size == len(d)
                # (direct: only the head was read; a compressed message: of its frame)
                assert (getattr(p, "inner", p)._data is None) == direct
    # a payload read after its bag's reader closed opens the file again
    assert bytes(lazy[-1][2].read()) == want[-1][2]


@pytest.mark.parametrize("codec", ["zstd", "lz4"])
@pytest.mark.parametrize("where", [0.25, 0.5, 0.75])
def test_a_corrupt_compressed_chunk_is_a_clear_error_not_wrong_pixels(tmp_path, survey, codec,
                                                                      where):
    """A chunk read in part cannot be checked, so every chunk a frame is decoded from is read
    whole and checked as rosbags checks it (the chunk's CRC, the codec's own checks): 64
    bytes zeroed in a compressed chunk's data (the chunk ``where`` through the bag) are a
    clear error, whether the navigation pass, placing or decoding meets them, never frames
    made of the wrong bytes."""
    from rosbags.highlevel import AnyReader

    from reefscout.errors import CorruptFileError

    bag = _rechunked(write_bag(survey, tmp_path / "s"), tmp_path / "z", codec, 60_000)
    with AnyReader([bag]) as reader:
        chunks = reader.readers[0].storage.storages[0].chunks
        assert len(chunks) >= 4 and all(c.compression == codec for c in chunks)
        c = chunks[int(where * len(chunks))]
        at = c.chunk_start_offset + 9 + 40 + len(c.compression) + c.compressed_size // 2
    path = next(bag.glob("*.mcap"))
    data = bytearray(path.read_bytes())
    data[at:at + 64] = bytes(64)
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptFileError, match="corrupt"):
        list(BagSource(bag))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_compressed_file_by_file_is_decompressed_once(tmp_path, survey, storage,
                                                            monkeypatch):
    """rosbag2's file compression (``dive_0.mcap.zstd``): rosbags decompresses the bag at
    every opening, a source opens it once per pass; now it is decompressed once per source,
    reads to the frames of the bag it was made from, and its temporary copy goes with the
    source and its records."""
    import gc

    from backports import zstd

    plain = write_bag(survey, tmp_path / "s", format="ros2-db3" if storage == "sqlite3"
                      else "ros2-mcap")
    fz = _copied_ros2(plain, tmp_path / "fz", storage=storage, compression="file")
    assert [p.suffix for p in fz.iterdir() if p.name != "metadata.yaml"] == [".zstd"]
    opened = []
    real_open = zstd.open
    monkeypatch.setattr(zstd, "open", lambda *a, **k: opened.append(1) or real_open(*a, **k))
    src = BagSource(fz)
    recs = list(src.records())
    got = [r.frame() for r in recs]
    assert len(list(src.records())) == len(recs)
    assert len(opened) == 1  # rosbags alone: once per opening, three here
    want = list(BagSource(plain))
    assert len(got) == len(want) == len(survey)
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a.image, b.image) and np.array_equal(a.range_m, b.range_m)
        assert np.array_equal(a.pose.rotation, b.pose.rotation)
        assert np.array_equal(a.pose.translation, b.pose.translation)
    unpacked = Path(src._unpacked.name)
    assert unpacked.is_dir()
    del src, recs, got
    gc.collect()
    assert not unpacked.exists()
    # cut short, it is a clear error, not a traceback from the decompressor
    from reefscout.errors import CorruptFileError

    z = next(fz.glob("*.zstd"))
    z.write_bytes(z.read_bytes()[: z.stat().st_size // 2])
    with pytest.raises(CorruptFileError, match="could not be decompressed"):
        BagSource(fz)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_compressed_message_by_message_reads_to_the_plain_bags_frames(tmp_path, survey,
                                                                           storage, monkeypatch):
    """rosbag2's per-message compression (each message a zstd frame), read directly: placing
    decompresses a message's first bytes only, decoding the whole message; the frames are
    the plain bag's, and a message cut short (the codec can tell) is a clear error."""
    import sqlite3

    from reefscout.errors import CorruptFileError

    plain = write_bag(survey, tmp_path / "s", format="ros2-db3" if storage == "sqlite3"
                      else "ros2-mcap")
    mz = _copied_ros2(plain, tmp_path / "mz", storage=storage, compression="message")
    from reefscout.field import payload

    whole = []  # messages decompressed whole by a payload
    real = payload.zstd_message
    monkeypatch.setattr(payload, "zstd_message", lambda d: whole.append(1) or real(d))
    recs = list(BagSource(mz).records())
    assert not whole  # placing: the heads alone
    want = list(BagSource(plain))
    got = [r.frame() for r in recs]
    assert len(whole) == 2 * len(recs)  # decoding: image and depth
    assert len(got) == len(want) == len(survey)
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a.image, b.image) and np.array_equal(a.range_m, b.range_m)
        assert np.array_equal(a.pose.translation, b.pose.translation)
    if storage != "sqlite3":
        return
    import shutil

    cut = shutil.copytree(mz, tmp_path / "cut")  # (a new file: connections cache pages)
    db = next(cut.glob("*.db3"))
    with sqlite3.connect(db) as con:  # the last image's frame loses its second half
        rowid, data = con.execute("SELECT messages.id, data FROM messages JOIN topics ON "
                                  "topic_id = topics.id WHERE topics.type LIKE '%Image' "
                                  "ORDER BY timestamp DESC LIMIT 1").fetchone()
        con.execute("UPDATE messages SET data = ? WHERE id = ?",
                    (bytes(data[:len(data) // 2]), rowid))
    with pytest.raises(CorruptFileError, match="does not decompress"):
        [r.frame() for r in BagSource(cut).records()]


def _split_bag(bag, out, storage: str):
    """The ROS 2 bag ``bag`` rewritten as one bag of two storage files (``ros2 bag record
    --max-bag-size``): its first messages in the first, the rest in the second, and one
    ``metadata.yaml`` listing both, as rosbag2 writes it."""
    from rosbags.rosbag2 import Reader
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    with Reader(bag) as r:
        half = r.message_count // 2
    out.mkdir()
    docs, names = [], []
    for i, part in enumerate((slice(None, half), slice(half, None))):
        tmp = _copied_ros2(bag, out.parent / f"{out.name}.part{i}", storage=storage, part=part)
        (f,) = [p for p in tmp.iterdir() if p.name != "metadata.yaml"]
        names.append(f"{out.name}_{i}{f.suffix}")
        f.rename(out / names[-1])
        docs.append(yaml.load((tmp / "metadata.yaml").read_text()))
    info, second = (d["rosbag2_bagfile_information"] for d in docs)
    end = max(x["starting_time"]["nanoseconds_since_epoch"] + x["duration"]["nanoseconds"]
              for x in (info, second))
    info["duration"]["nanoseconds"] = end - info["starting_time"]["nanoseconds_since_epoch"]
    info["message_count"] += second["message_count"]
    info["relative_file_paths"] = names
    info["files"] = [dict(f, path=n) for f, n in zip(info["files"] + second["files"], names,
                                                      strict=True)]
    for a, b in zip(info["topics_with_message_count"], second["topics_with_message_count"],
                    strict=True):
        assert a["topic_metadata"]["name"] == b["topic_metadata"]["name"]
        a["message_count"] += b["message_count"]
    with open(out / "metadata.yaml", "w") as f:
        yaml.dump(docs[0], f)
    return out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_split_into_files_is_read_directly_file_after_file(tmp_path, survey, storage):
    """A long dive is recorded as several storage files (``--max-bag-size``): they are read
    directly, one after the other as rosbags reads them (its bytes, its order), and the
    frames are those of the bag in one file."""
    from rosbags.highlevel import AnyReader

    from reefscout.field import bag_direct

    one = write_bag(survey, tmp_path / "s", format="ros2-db3" if storage == "sqlite3"
                    else "ros2-mcap")
    split = _split_bag(one, tmp_path / "split", storage)
    with AnyReader([split]) as reader:
        assert len(reader.readers[0].storage.storages) == 2
        plan = bag_direct._plan(reader)
        assert plan is not None and len(plan[1]) == 2
        conns = list(reader.connections)
        want = [(c.topic, t, bytes(d)) for c, t, d in reader.messages(connections=conns)]
        for lazy in (False, True):
            got = [(c.topic, t, bytes(p.read() if lazy else p))
                   for c, t, p in bag_direct.messages(reader, conns, lazy=lazy)]
            assert got == want
    a, b = list(BagSource(split)), list(BagSource(one))
    assert len(a) == len(b) == len(survey)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.image, y.image) and np.array_equal(x.range_m, y.range_m)
        assert x.timestamp_s == y.timestamp_s


def test_a_ros1_recording_split_into_bags_is_one_source(tmp_path, survey):
    """``rosbag record --split`` leaves ``dive_0.bag``, ``dive_1.bag``, ...: their folder is
    one survey, read directly bag by bag and merged by time as rosbags' ``AnyReader`` merges
    them (its bytes, its order), to the frames of the recording in one bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Reader

    from reefscout.field import bag_direct
    from reefscout.field.sources import is_bag, open_survey

    one = write_bag(survey, tmp_path / "one.bag", format="ros1")
    folder = tmp_path / "dive"
    folder.mkdir()
    with Reader(one) as r:
        half = r.message_count // 2
    for i, part in enumerate((slice(None, half), slice(half, None))):
        _copied_ros1(one, folder / f"dive_{i}.bag", part=part)
    assert is_bag(folder)
    paths = sorted(folder.glob("*.bag"))
    with AnyReader(paths) as reader:
        plan = bag_direct._plan(reader)
        assert plan is not None and len(plan[1]) == 2
        topics = sorted({c.topic for c in reader.connections})
        for chosen in ([topics[0]], topics):
            cs = [c for c in reader.connections if c.topic in chosen]
            want = [(c.topic, t, bytes(d)) for c, t, d in reader.messages(connections=cs)]
            for lazy in (False, True):
                got = [(c.topic, t, bytes(p.read() if lazy else p))
                       for c, t, p in bag_direct.messages(reader, cs, lazy=lazy)]
                assert got == want and len(got) > 0
    a, b = list(open_survey(folder)), list(BagSource(one))
    assert len(a) == len(b) == len(survey)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.image, y.image) and np.array_equal(x.range_m, y.range_m)
        assert x.timestamp_s == y.timestamp_s
