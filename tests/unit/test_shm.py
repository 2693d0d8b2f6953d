"""delta_ros.shm: which Fast DDS port files are stale (half made by a killed process)."""

import os

from delta_ros.shm import mapped_files, remove_stale_port_segments, stale_port_segments


def _touch(path, age_s, now):
    path.write_bytes(b"")
    os.utime(path, (now - age_s, now - age_s))


def test_only_old_unlocked_unmapped_port_segments_are_stale(tmp_path):
    now = 1_000_000.0
    _touch(tmp_path / "fastrtps_port7001", 120, now)  # stale: old, no lock file, not mapped
    _touch(tmp_path / "sem.fastrtps_port7001_mutex", 120, now)
    _touch(tmp_path / "fastrtps_port7002", 120, now)  # has its listener's lock file
    _touch(tmp_path / "fastrtps_port7002_el", 120, now)
    _touch(tmp_path / "fastrtps_port7003", 5, now)  # being made right now
    _touch(tmp_path / "fastrtps_port7004", 120, now)  # mapped by a process
    _touch(tmp_path / "fastrtps_0123456789abcdef", 120, now)  # a writer's data segment
    found = stale_port_segments(tmp_path, 60.0, mapped={"fastrtps_port7004"}, now=now)
    assert [p.name for p in found] == ["fastrtps_port7001"]


def test_removing_takes_the_mutex_too(tmp_path):
    old = 1_000.0
    for name in ("fastrtps_port7001", "sem.fastrtps_port7001_mutex", "fastrtps_port7002_el"):
        (tmp_path / name).write_bytes(b"")
        os.utime(tmp_path / name, (old, old))
    assert remove_stale_port_segments(tmp_path, 60.0) == ["fastrtps_port7001"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fastrtps_port7002_el"]


def test_a_mapped_shm_file_is_seen_in_proc(tmp_path):
    import mmap

    path = "/dev/shm/delta_test_mapped_probe"
    with open(path, "wb+") as stream:
        stream.write(b"\0" * 4096)
        stream.flush()
        view = mmap.mmap(stream.fileno(), 4096)
        try:
            assert "delta_test_mapped_probe" in mapped_files()
        finally:
            view.close()
            os.unlink(path)
