//! All-or-nothing output folders: a command writes its files into a hidden staging folder
//! next to the destination, then renames it into place, so that a failed run leaves no
//! half-written output.

use super::Failure;
use std::path::{Path, PathBuf};

/// A staging folder `.<name>.tmp<pid>` next to `out`, removed on drop unless committed.
pub struct Staging {
    tmp: PathBuf,
    out: PathBuf,
    committed: bool,
}

impl Staging {
    /// Checks that `out` does not exist or is an empty folder (bad input otherwise: nothing is
    /// overwritten), and creates the staging folder.
    pub fn new(out: &Path) -> Result<Self, Failure> {
        if out.exists() {
            let empty = std::fs::read_dir(out)
                .map(|mut d| d.next().is_none())
                .unwrap_or(false);
            if !empty {
                return Err(Failure::Input(format!(
                    "{}: exists and is not an empty folder (nothing is overwritten; remove it or \
                     choose another --out)",
                    out.display()
                )));
            }
        }
        let name = out
            .file_name()
            .ok_or_else(|| Failure::Input(format!("--out {}: not a folder name", out.display())))?;
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp{}", std::process::id()));
        let tmp = parent.join(tmp_name);
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(Failure::Output)?;
        Ok(Self {
            tmp,
            out: out.to_path_buf(),
            committed: false,
        })
    }

    /// The staging folder: write everything here.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Renames the staging folder to the destination (replacing an empty folder).
    pub fn commit(mut self) -> Result<(), Failure> {
        if self.out.is_dir() {
            // Empty, checked in `new`; rename(2) replaces an empty folder, but be explicit.
            std::fs::remove_dir(&self.out).map_err(Failure::Output)?;
        }
        std::fs::rename(&self.tmp, &self.out).map_err(Failure::Output)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Maps a library error raised while writing into the staging folder to an output failure.
pub fn output_error(e: gcpose::Error) -> Failure {
    Failure::Output(std::io::Error::other(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_uncommitted_staging_folder_leaves_nothing_and_a_committed_one_moves_in_place() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let out = tmp.path().join("out");
        {
            let s = Staging::new(&out).ok().expect("staging");
            std::fs::write(s.path().join("a.txt"), "a").expect("write");
            // Dropped without commit: as when a later step fails.
        }
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
        let s = Staging::new(&out).ok().expect("staging");
        std::fs::write(s.path().join("a.txt"), "a").expect("write");
        assert!(s.commit().is_ok());
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "a");
        let names: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
        // A non-empty destination is refused before anything is created.
        assert!(matches!(Staging::new(&out), Err(Failure::Input(m)) if m.contains("not an empty")));
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
        // An empty one is replaced.
        let empty = tmp.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        let s = Staging::new(&empty).ok().expect("staging");
        std::fs::write(s.path().join("b.txt"), "b").expect("write");
        assert!(s.commit().is_ok());
        assert!(empty.join("b.txt").is_file());
    }
}
