//! Outputs are written whole or not at all: on a full file system a run fails, naming the
//! file, and leaves the old file as it was and no temporary file behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{fails_with, s, scratch, sinscal};

/// A small tmpfs mounted on a scratch directory, unmounted when dropped; `None` where this
/// test may not mount (not root, no mount namespace rights in CI).
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(name: &str) -> Option<Self> {
        let dir = scratch("outputs", name);
        let mounted = Command::new("mount").args(["-t", "tmpfs", "-o", "size=256k", "tmpfs", s(&dir)]).output().ok()?.status.success();
        if !mounted {
            let _ = std::fs::remove_dir(&dir);
            return None;
        }
        Some(Self(dir))
    }

    /// Fills the file system to the last byte.
    fn fill(&self) {
        use std::io::Write;
        let mut filler = std::fs::File::create(self.0.join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while filler.write_all(&block).is_ok() {}
        while filler.write_all(&block[..1]).is_ok() {}
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

#[test]
fn a_full_disk_leaves_the_old_outputs_whole_and_no_temporary_files() {
    let Some(disk) = SmallDisk::mount("full") else {
        eprintln!("cannot mount a tmpfs here: the atomic writer is tested by sinscal::output_file's unit tests only");
        return;
    };
    let json = disk.0.join("result.json");
    let csv = disk.0.join("sim.csv");
    std::fs::write(&json, "old result").unwrap();
    std::fs::write(&csv, "old recording").unwrap();
    disk.fill();
    let out = sinscal(["calibrate", "--config", "config/short.toml", "--transport", "in-process", "-q", "--json", s(&json)]);
    fails_with(out, &[s(&json)]);
    let out = sinscal(["simulate", "--config", "config/short.toml", "--out", s(&csv)]);
    fails_with(out, &[s(&csv)]);
    assert_eq!(std::fs::read_to_string(&json).unwrap(), "old result");
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), "old recording");
    assert_eq!(entries(&disk.0), ["filler", "result.json", "sim.csv"], "temporary files left behind");
}
