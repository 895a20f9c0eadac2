//! Which files a command may read and write: the one place where every command's paths are
//! checked.
//!
//! * **Inputs** (scenario, calibration, identify and marker files) must be regular files: a
//!   FIFO, socket or device is refused before it is opened (opening a FIFO waits for a writer
//!   forever), and the file is opened without blocking and checked once more ([`open_input`]).
//! * **Outputs** (`--trajectory`, `--out` and its sidecar, `--capture`, `--residuals`,
//!   `--history`) must be absent or a regular file, not a symbolic link, and none of the
//!   command's inputs, compared by device and inode so that a hard or symbolic link to the
//!   scenario is caught ([`check_output`]).
//! * **Whole-file outputs** are written to a unique temporary file next to the target and
//!   renamed onto it when complete ([`Replacement`]): the target is checked again just before
//!   the rename, and a failure or an early return removes the temporary and leaves the old file
//!   as it was.
//! * **Standard output** is written with [`outln!`](crate::outln), which returns an error
//!   instead of panicking: a closed pipe ends the command quietly ([`CliError::ClosedPipe`]),
//!   any other failure (a full disk) is an error with exit status 1.

use std::fs::{File, Metadata};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::CliError;

/// Writes one line to standard output, or returns the [`CliError`] of a failed write (from
/// [`stdout_error`]). Use it with `?` wherever a command prints its results (never `println!`,
/// which panics when the write fails).
macro_rules! outln {
    () => {
        $crate::files::write_stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::files::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Writes `args` to standard output (see [`outln!`](crate::outln)).
///
/// # Errors
/// [`stdout_error`] of the failed write.
pub fn write_stdout(args: std::fmt::Arguments<'_>) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args).map_err(stdout_error)
}

/// Flushes standard output (at the end of a command).
///
/// # Errors
/// [`stdout_error`] of the failed flush.
pub fn flush_stdout() -> Result<(), CliError> {
    std::io::stdout().flush().map_err(stdout_error)
}

/// A failed write to standard output: a closed pipe (the reader has what it wanted, as with
/// `| head`) ends the command quietly; anything else is a run-time error naming the cause.
pub fn stdout_error(e: std::io::Error) -> CliError {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        CliError::ClosedPipe
    } else {
        CliError::run(format!("cannot write to standard output: {e}"))
    }
}

/// Why a file of this kind cannot be read or written as a regular file (`None`: it can).
fn not_regular(m: &Metadata) -> Option<&'static str> {
    let t = m.file_type();
    if t.is_file() {
        return None;
    }
    if t.is_symlink() {
        return Some("is a symbolic link; give the file it points to, or another path");
    }
    if t.is_dir() {
        return Some("is a directory; give a file path");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return Some("is a FIFO (named pipe), not a regular file; give a file path");
        }
        if t.is_socket() {
            return Some("is a socket, not a regular file; give a file path");
        }
        if t.is_char_device() || t.is_block_device() {
            return Some("is a device, not a regular file; give a file path");
        }
    }
    Some("is not a regular file (a FIFO, socket or device); give a file path")
}

/// Opens an input file for reading: it must be a regular file (symbolic links are followed).
/// A FIFO, socket, device or directory is refused without blocking.
///
/// # Errors
/// A user error (exit 2) naming the file and what it is.
pub fn open_input(path: &Path) -> Result<File, CliError> {
    let fail = |e: &dyn std::fmt::Display| {
        CliError::user(format!("{}: cannot read the file: {e}", path.display()))
    };
    let refuse = |why: &str| CliError::user(format!("{}: {why}", path.display()));
    let meta = std::fs::metadata(path).map_err(|e| fail(&e))?;
    if let Some(why) = not_regular(&meta) {
        return Err(refuse(why));
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        // Should the path become a FIFO between the check and the open, the open does not
        // wait for a writer (the check below then refuses it).
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path).map_err(|e| fail(&e))?;
    let meta = file.metadata().map_err(|e| fail(&e))?;
    if let Some(why) = not_regular(&meta) {
        return Err(refuse(why));
    }
    Ok(file)
}

/// One input of a command, for [`check_output`]: what it is ("the scenario file") and where.
pub type Input<'a> = (&'a str, &'a Path);

/// Checks that `path` may be written as the output `flag` (`--trajectory`): absent, or a
/// regular file that is not a symbolic link and none of `inputs` (compared by device and
/// inode, so a hard link or a symbolic link to an input is caught).
///
/// # Errors
/// A user error (exit 2) `FLAG PATH: why`.
pub fn check_output(flag: &str, path: &Path, inputs: &[Input<'_>]) -> Result<(), CliError> {
    let refuse = |why: &str| CliError::user(format!("{flag} {}: {why}", path.display()));
    let meta = match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(refuse(&format!("cannot check the file: {e}"))),
        Ok(m) => m,
    };
    if let Some(why) = not_regular(&meta) {
        return Err(refuse(why));
    }
    for (what, input) in inputs {
        // Only regular inputs are opened for the comparison (opening a FIFO could block; a
        // regular output cannot be one anyway).
        let regular = std::fs::metadata(input).is_ok_and(|m| m.is_file());
        if regular && same_file::is_same_file(path, input).unwrap_or(false) {
            return Err(refuse(&format!(
                "is {what} {} (the same file, by device and inode); give another file for the \
                 output",
                input.display()
            )));
        }
    }
    Ok(())
}

/// A whole-file output being written: a new temporary file next to the target, renamed onto it
/// by [`Replacement::commit`]. Dropped without a commit (an error, an early return), the
/// temporary is removed and the target is as it was.
#[derive(Debug)]
pub struct Replacement {
    flag: String,
    target: PathBuf,
    inputs: Vec<(String, PathBuf)>,
    tmp: tempfile::NamedTempFile,
}

impl Replacement {
    /// Checks the target ([`check_output`]), creates its parent directories and a temporary
    /// file `.NAME.XXXXXX.tmp` next to it (with the mode of the file it replaces, or that of a
    /// new file).
    ///
    /// # Errors
    /// [`check_output`]'s; a run-time error if the directory or the file cannot be made.
    pub fn create(flag: &str, target: &Path, inputs: &[Input<'_>]) -> Result<Self, CliError> {
        check_output(flag, target, inputs)?;
        let fail =
            |e: &dyn std::fmt::Display| CliError::run(format!("{flag} {}: {e}", target.display()));
        let name = target.file_name().ok_or_else(|| {
            CliError::user(format!("{flag} {}: not a file name", target.display()))
        })?;
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        std::fs::create_dir_all(dir).map_err(|e| fail(&e))?;
        let mut prefix = std::ffi::OsString::from(".");
        prefix.push(name);
        prefix.push(".");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        #[cfg(unix)]
        let permissions = {
            use std::os::unix::fs::PermissionsExt;
            // A new file gets 0666 less the umask, as File::create would give it.
            let mode = std::fs::metadata(target).map_or(0o666, |m| m.permissions().mode() & 0o777);
            std::fs::Permissions::from_mode(mode)
        };
        #[cfg(unix)]
        builder.permissions(permissions);
        let tmp = builder.tempfile_in(dir).map_err(|e| fail(&e))?;
        Ok(Self {
            flag: flag.to_owned(),
            target: target.to_path_buf(),
            inputs: inputs
                .iter()
                .map(|(w, p)| ((*w).to_owned(), p.to_path_buf()))
                .collect(),
            tmp,
        })
    }

    /// The temporary file, to write the output into.
    pub fn file(&mut self) -> &mut File {
        self.tmp.as_file_mut()
    }

    /// Syncs the temporary file, checks the target once more (it may have changed since
    /// [`Replacement::create`]) and renames the temporary onto it; onto an absent target the
    /// rename refuses to replace a file that appeared meanwhile.
    ///
    /// # Errors
    /// [`check_output`]'s; a run-time error if the sync or the rename fails (the temporary is
    /// then removed and the target is as it was).
    pub fn commit(self) -> Result<(), CliError> {
        let fail = |e: &dyn std::fmt::Display| {
            CliError::run(format!("{} {}: {e}", self.flag, self.target.display()))
        };
        self.tmp.as_file().sync_all().map_err(|e| fail(&e))?;
        let inputs: Vec<Input<'_>> = self
            .inputs
            .iter()
            .map(|(w, p)| (w.as_str(), p.as_path()))
            .collect();
        check_output(&self.flag, &self.target, &inputs)?;
        let absent = std::fs::symlink_metadata(&self.target)
            .is_err_and(|e| e.kind() == std::io::ErrorKind::NotFound);
        let flag = self.flag.clone();
        let target = self.target.clone();
        let persisted = if absent {
            self.tmp.persist_noclobber(&target)
        } else {
            self.tmp.persist(&target)
        };
        persisted.map(drop).map_err(|e| {
            CliError::run(format!(
                "{flag} {}: cannot rename the temporary file onto it: {}",
                target.display(),
                e.error
            ))
        })
    }
}
