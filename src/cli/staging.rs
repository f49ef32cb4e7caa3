//! All-or-nothing output folders: a command writes its files into a hidden staging folder
//! next to the destination, then renames it into place, so that a failed run leaves no
//! half-written output. [`Staging`] makes a new folder (`synth`, `refine`: a non-empty `--out`
//! is refused); [`Replacing`] replaces a set of files in a folder that may hold an earlier
//! run's (`calibrate`), only when the new run has succeeded.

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
        std::fs::create_dir_all(&tmp).map_err(|e| {
            output_at(
                out,
                format!("cannot create the output folder ({}: {e})", tmp.display()),
                e,
            )
        })?;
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
            std::fs::remove_dir(&self.out)
                .map_err(|e| output_at(&self.out, format!("cannot replace it: {e}"), e))?;
        }
        std::fs::rename(&self.tmp, &self.out).map_err(|e| {
            output_at(
                &self.out,
                format!("cannot move {} into place: {e}", self.tmp.display()),
                e,
            )
        })?;
        self.committed = true;
        Ok(())
    }
}

/// An output failure at `path`: the message names it, the kind is `e`'s.
fn output_at(path: &Path, message: String, e: std::io::Error) -> Failure {
    Failure::Output(std::io::Error::new(
        e.kind(),
        format!("{}: {message}", path.display()),
    ))
}

/// New versions of some files of a folder, staged in a hidden subfolder
/// `<out>/.gcpose-staging.<pid>` and moved over the old ones by [`Replacing::commit`], each
/// by one rename(2). Until then the folder's files are untouched; dropped uncommitted (a
/// failed run), the staging subfolder is removed and nothing else changes.
pub struct Replacing {
    tmp: PathBuf,
    out: PathBuf,
}

impl Replacing {
    /// Creates `out` if needed and the staging subfolder in it.
    pub fn new(out: &Path) -> Result<Self, Failure> {
        std::fs::create_dir_all(out)
            .map_err(|e| output_at(out, format!("cannot create the output folder: {e}"), e))?;
        let tmp = out.join(format!(".gcpose-staging.{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir(&tmp)
            .map_err(|e| output_at(out, format!("cannot write in the folder: {e}"), e))?;
        Ok(Self {
            tmp,
            out: out.to_path_buf(),
        })
    }

    /// The staging subfolder: write the new files here.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Moves every file of the staging subfolder over the file of the same name in the
    /// folder.
    pub fn commit(self) -> Result<(), Failure> {
        let entries =
            std::fs::read_dir(&self.tmp).map_err(|e| output_at(&self.tmp, e.to_string(), e))?;
        for entry in entries {
            let entry = entry.map_err(|e| output_at(&self.tmp, e.to_string(), e))?;
            let to = self.out.join(entry.file_name());
            std::fs::rename(entry.path(), &to)
                .map_err(|e| output_at(&to, format!("cannot replace it: {e}"), e))?;
        }
        Ok(())
    }
}

impl Drop for Replacing {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.tmp);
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

    #[test]
    fn replacing_keeps_the_old_files_until_commit_and_leaves_others() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let out = tmp.path().join("out");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("a.txt"), "old a").unwrap();
        std::fs::write(out.join("mine.txt"), "the user's").unwrap();
        {
            let r = Replacing::new(&out).ok().expect("staging");
            std::fs::write(r.path().join("a.txt"), "new a").unwrap();
            // Dropped without commit: as when the run fails.
        }
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "old a");
        assert_eq!(
            std::fs::read_dir(&out).unwrap().count(),
            2,
            "no staging left"
        );
        let r = Replacing::new(&out).ok().expect("staging");
        std::fs::write(r.path().join("a.txt"), "new a").unwrap();
        std::fs::write(r.path().join("b.txt"), "new b").unwrap();
        assert!(r.commit().is_ok());
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "new a");
        assert_eq!(std::fs::read_to_string(out.join("b.txt")).unwrap(), "new b");
        assert_eq!(
            std::fs::read_to_string(out.join("mine.txt")).unwrap(),
            "the user's"
        );
        assert_eq!(
            std::fs::read_dir(&out).unwrap().count(),
            3,
            "no staging left"
        );
    }

    #[test]
    fn an_unwritable_destination_is_named() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let file = tmp.path().join("file");
        std::fs::write(&file, "x").unwrap();
        // A folder under a plain file cannot be created.
        let out = file.join("out");
        for failure in [Staging::new(&out).err(), Replacing::new(&out).err()] {
            match failure {
                Some(Failure::Output(e)) => {
                    assert!(e.to_string().contains(&out.display().to_string()), "{e}")
                }
                _ => panic!("expected an output failure naming {}", out.display()),
            }
        }
    }
}
