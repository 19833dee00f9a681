"""The journaled store: replay, torn tails, damage, compaction, folder detection, read-only."""

import itertools
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gmark_rdf.errors import ConfigError, NotFoundError, QueryError, StoreUnavailableError
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf import journal as journal_module
from gmark_rdf.rdf import journal_format
from gmark_rdf.rdf.journal import (
    JOURNAL_NAME,
    JournaledStore,
    JournalError,
    JournalWriter,
    open_scene_writer,
    open_store_folder,
)
from gmark_rdf.rdf.store import OxigraphStore
from tests.conftest import random_scene


def scene_text(seed, scene_id=None):
    raw = random_scene(seed)
    if scene_id:
        raw["scene_id"] = scene_id
    return build_scene_graph(raw).text


def snapshot(store):
    return {sid: set(store.scene_quads(sid)) for sid in store.scene_ids()}


def test_replay_gives_back_puts_replacements_deletes_and_updates(tmp_path):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    s.put_scene("b", scene_text(2, "b"))
    s.put_scene("a", scene_text(3, "a"))  # replaced
    assert s.delete_scene("b") and not s.delete_scene("b")
    s.put_scene("c", scene_text(4, "c"))
    s.update_raw("INSERT DATA { GRAPH <urn:notes> { <urn:x> <urn:p> 1 } }")
    before = snapshot(s)
    notes = s.select("SELECT ?o WHERE { GRAPH <urn:notes> { <urn:x> <urn:p> ?o } }")
    s.close()
    again = JournaledStore(tmp_path)
    assert snapshot(again) == before and sorted(before) == ["a", "c"]
    again.close()
    again = JournaledStore(tmp_path)
    assert again.select("SELECT ?o WHERE { GRAPH <urn:notes> { <urn:x> <urn:p> ?o } }") == notes
    assert again.triple_count("a") == scene_text(3, "a").triples


def test_a_torn_last_record_is_cut_off_and_writing_goes_on(tmp_path):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    size_after_a = (tmp_path / JOURNAL_NAME).stat().st_size
    s.put_scene("b", scene_text(2, "b"))
    s.close()
    path = tmp_path / JOURNAL_NAME
    for cut in (size_after_a + 5, path.stat().st_size - 1):  # torn header, torn payload
        data = path.read_bytes()
        path.write_bytes(data[:cut])
        again = JournaledStore(tmp_path)
        assert again.scene_ids() == ["a"]
        assert path.stat().st_size == size_after_a  # the torn bytes are gone
        again.put_scene("b", scene_text(2, "b"))
        again.close()
        third = JournaledStore(tmp_path)
        assert third.scene_ids() == ["a", "b"]
        third.close()
        path.write_bytes(data)


def _flip_inside_the_first_record(data: bytearray) -> None:
    data[200] ^= 0xFF


def _corrupt_the_first_length(data: bytearray) -> None:
    data[len(journal_format.MAGIC) + 5] = 0x7F  # now points past the end of the file


@pytest.mark.parametrize("damage", [_flip_inside_the_first_record, _corrupt_the_first_length],
                         ids=["payload", "length"])
def test_damage_before_the_last_record_refuses_to_open(tmp_path, damage):
    # a corrupt length is damage too, not a torn tail to cut off
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    s.put_scene("b", scene_text(2, "b"))
    s.close()
    path = tmp_path / JOURNAL_NAME
    data = bytearray(path.read_bytes())
    damage(data)
    path.write_bytes(bytes(data))
    with pytest.raises(JournalError, match="damaged at byte"):
        JournaledStore(tmp_path)
    assert path.read_bytes() == bytes(data)  # nothing dropped


def test_a_journal_written_before_n_triples_puts_still_opens(tmp_path):
    # puts were TriG records ("P") until 2026-12-15; a folder from then must keep working
    a, b = scene_text(1, "a"), scene_text(2, "b")
    records = [journal_format.frame(b"P", t.graph.encode() + b"\n" + t.trig()) for t in (a, b)]
    (tmp_path / JOURNAL_NAME).write_bytes(journal_format.MAGIC + b"".join(records))
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(3, "a"))  # replaces the old record's graph
    s.close()
    again = JournaledStore(tmp_path)
    assert again.scene_ids() == ["a", "b"]
    assert again.triple_count("a") == scene_text(3, "a").triples
    assert again.triple_count("b") == b.triples


def test_not_a_journal(tmp_path):
    (tmp_path / JOURNAL_NAME).write_bytes(b"something else entirely\n")
    with pytest.raises(JournalError, match="not a gmark journal"):
        JournaledStore(tmp_path)


def test_compaction_drops_superseded_versions_while_running_and_on_open(tmp_path, monkeypatch):
    s = JournaledStore(tmp_path)
    for k in range(5):
        s.put_scene("a", scene_text(k, "a"))
    s.put_scene("b", scene_text(9, "b"))
    s.update_raw("INSERT DATA { GRAPH <urn:notes> { <urn:x> <urn:p> 1 } }")
    before = snapshot(s)
    s.close()
    size = (tmp_path / JOURNAL_NAME).stat().st_size
    monkeypatch.setattr(journal_module, "_COMPACT_MIN_BYTES", 1)
    again = JournaledStore(tmp_path)  # compacts on open
    compacted = (tmp_path / JOURNAL_NAME).stat().st_size
    assert compacted < size and snapshot(again) == before
    sizes = []
    for k in range(6):  # replacing crosses the line again: compacted while running
        again.put_scene("a", scene_text(20 + k, "a"))
        sizes.append((tmp_path / JOURNAL_NAME).stat().st_size)
    # a put record holds N-Triples, ~3x the compacted TriG of the same graph: the rule (dead
    # records < half the file after each write) bounds the file by ~2 x (live + one record)
    record = len(scene_text(20, "a").ntriples())
    assert max(sizes) < 2 * (compacted + record)
    assert any(later < earlier for earlier, later in itertools.pairwise(sizes))
    again.put_scene("c", scene_text(10, "c"))
    assert again.delete_scene("b")
    after = snapshot(again)
    again.close()
    third = JournaledStore(tmp_path)
    assert snapshot(third) == after and sorted(after) == ["a", "c"]
    assert third.select("SELECT ?o WHERE { GRAPH <urn:notes> { <urn:x> <urn:p> ?o } }")
    third.close()


def test_a_zero_filled_tail_is_cut_off(tmp_path):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    s.close()
    path = tmp_path / JOURNAL_NAME
    path.write_bytes(path.read_bytes() + bytes(4096))  # a torn page after a power loss
    again = JournaledStore(tmp_path)
    assert again.scene_ids() == ["a"]
    again.close()


def test_a_second_writer_is_refused_but_a_reader_sees_the_data(tmp_path):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    with pytest.raises(StoreUnavailableError, match="in use"):
        JournaledStore(tmp_path)
    reader = open_store_folder(tmp_path, read_only=True)
    assert reader.scene_ids() == ["a"]
    with pytest.raises(StoreUnavailableError, match="read-only"):
        reader.put_scene("b", scene_text(2, "b"))
    reader.close()
    s.close()


@pytest.mark.parametrize(("update", "error"), [
    ("INSERT DATA { this is not sparql", QueryError),  # refused before journaling
    ("DROP GRAPH <urn:missing>", QueryError),  # fails on the data: rolled back, 400
])
def test_a_failed_update_leaves_nothing_in_the_journal(tmp_path, update, error):
    s = JournaledStore(tmp_path)
    size = (tmp_path / JOURNAL_NAME).stat().st_size
    with pytest.raises(error):
        s.update_raw(update)
    assert (tmp_path / JOURNAL_NAME).stat().st_size == size
    s.close()
    JournaledStore(tmp_path).close()  # and the journal still opens


def test_a_failed_journal_write_leaves_no_partial_record(tmp_path, monkeypatch):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    size = (tmp_path / JOURNAL_NAME).stat().st_size
    real_write = os.write

    def short_then_fail(fd, data):
        if fd == s._fd and len(data) > 100:
            real_write(fd, bytes(data[:50]))
            raise OSError(28, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(journal_module.os, "write", short_then_fail)
    with pytest.raises(StoreUnavailableError, match="cannot write the journal"):
        s.put_scene("b", scene_text(2, "b"))
    monkeypatch.undo()
    assert (tmp_path / JOURNAL_NAME).stat().st_size == size
    assert s.scene_ids() == ["a"]  # journal first: the store was not touched
    s.close()
    assert JournaledStore(tmp_path).scene_ids() == ["a"]


def test_folder_detection(tmp_path):
    new = open_store_folder(tmp_path / "new")
    assert isinstance(new, JournaledStore)
    new.close()
    rocks = open_store_folder(tmp_path / "rocks", "rocksdb")
    assert type(rocks) is OxigraphStore
    rocks.put_scene("a", scene_text(1, "a"))
    rocks.close()
    again = open_store_folder(tmp_path / "rocks")  # auto: what the folder holds
    assert type(again) is OxigraphStore and again.scene_ids() == ["a"]
    again.close()
    with pytest.raises(ConfigError, match="holds a rocksdb store"):
        open_store_folder(tmp_path / "rocks", "journal")
    with pytest.raises(ConfigError, match="holds a journal store"):
        open_store_folder(tmp_path / "new", "rocksdb")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="neither empty nor"):
        open_store_folder(tmp_path / "other")
    with pytest.raises(NotFoundError):
        open_store_folder(tmp_path / "missing", read_only=True)
    with pytest.raises(ConfigError, match="unknown store engine"):
        open_store_folder(tmp_path / "x", "sqlite")


def test_sigkill_right_after_acknowledged_writes_keeps_them(tmp_path):
    """Writes returned by put_scene (journal file written, no fsync) survive a killed process."""
    code = f"""
import os, signal, sys
sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.journal import JournaledStore
from tests.conftest import random_scene
s = JournaledStore({str(tmp_path)!r}, flush_each_write=False)
for k in range(5):
    raw = random_scene(k)
    raw["scene_id"] = f"s{{k}}"
    s.put_scene(raw["scene_id"], build_scene_graph(raw).text)
print("acked", flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == -9 and "acked" in proc.stdout, proc.stderr
    assert JournaledStore(tmp_path).scene_ids() == [f"s{k}" for k in range(5)]


def test_flushes_from_other_threads_survive_compactions(tmp_path, monkeypatch):
    import threading

    monkeypatch.setattr(journal_module, "_COMPACT_MIN_BYTES", 1)
    s = JournaledStore(tmp_path, flush_each_write=False)
    errors: list[BaseException] = []
    stop = threading.Event()

    def flusher() -> None:
        while not stop.is_set():
            try:
                s.flush()
            except BaseException as exc:  # collected and asserted below
                errors.append(exc)
                return

    threads = [threading.Thread(target=flusher) for _ in range(2)]
    for t in threads:
        t.start()
    texts = [scene_text(k, "a") for k in range(4)]
    for k in range(40):
        s.put_scene("a", texts[k % 4])
    stop.set()
    for t in threads:
        t.join()
    assert errors == []
    s.close()
    assert JournaledStore(tmp_path).scene_ids() == ["a"]


def test_a_writer_appends_what_the_next_open_replays(tmp_path):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    s.put_scene("b", scene_text(2, "b"))
    assert s.delete_scene("b")
    s.close()
    w = open_scene_writer(tmp_path, flush_each_write=False)
    assert isinstance(w, JournalWriter)
    w.put_scene("a", scene_text(3, "a"))  # replaces a
    w.put_scene("c", scene_text(4, "c"))
    w.close()
    again = JournaledStore(tmp_path)
    assert again.scene_ids() == ["a", "c"]
    assert again.triple_count("a") == scene_text(3, "a").triples
    again.close()
    new = open_scene_writer(tmp_path / "new")  # a new folder becomes a journal
    new.put_scene("x", scene_text(5, "x"))
    new.close()
    assert JournaledStore(tmp_path / "new").scene_ids() == ["x"]


def test_a_writer_cuts_off_a_torn_tail_and_refuses_damage(tmp_path):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    s.put_scene("b", scene_text(2, "b"))
    s.close()
    path = tmp_path / JOURNAL_NAME
    whole = path.read_bytes()
    path.write_bytes(whole[:-7])  # b torn
    w = JournalWriter(tmp_path)
    w.put_scene("c", scene_text(3, "c"))
    w.close()
    again = JournaledStore(tmp_path)
    assert again.scene_ids() == ["a", "c"]  # c is not behind torn bytes
    again.close()
    damaged = bytearray(whole)
    _flip_inside_the_first_record(damaged)
    path.write_bytes(bytes(damaged))
    with pytest.raises(JournalError, match="damaged at byte"):
        JournalWriter(tmp_path)
    assert path.read_bytes() == bytes(damaged)  # nothing written, nothing dropped
    path.write_bytes(b"not a journal at all")
    with pytest.raises(JournalError, match="not a gmark journal"):
        JournalWriter(tmp_path)


def test_a_writer_never_writes_beside_an_open_store(tmp_path):
    s = JournaledStore(tmp_path)
    s.put_scene("a", scene_text(1, "a"))
    size = (tmp_path / JOURNAL_NAME).stat().st_size
    with pytest.raises(StoreUnavailableError, match="in use"):
        open_scene_writer(tmp_path)
    assert (tmp_path / JOURNAL_NAME).stat().st_size == size
    s.close()
    w = open_scene_writer(tmp_path)
    with pytest.raises(StoreUnavailableError, match="in use"):
        JournaledStore(tmp_path)  # and the other way round
    w.close()


def test_a_writer_of_a_rocksdb_folder_is_its_store(tmp_path):
    rocks = open_store_folder(tmp_path, "rocksdb")
    rocks.close()
    w = open_scene_writer(tmp_path)
    assert type(w) is OxigraphStore
    w.put_scene("a", scene_text(1, "a"))
    w.close()
    assert open_store_folder(tmp_path).scene_ids() == ["a"]
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="neither empty nor"):
        open_scene_writer(tmp_path / "other")
