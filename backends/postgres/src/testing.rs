//! A throwaway PostgreSQL server for tests and benchmarks: `initdb` into a temporary directory and
//! `pg_ctl start` listening only on a Unix socket in that directory (no TCP port), stopped and
//! removed when dropped.
//!
//! The server binaries are found on `PATH` (`initdb`), through `pg_config --bindir`, or in
//! Debian's versioned directories (`/usr/lib/postgresql/<version>/bin`, the newest). `initdb`
//! refuses to run as root: as root the server runs as the user `postgres` (which Debian's
//! `postgresql` package creates; `runuser -u postgres`), with its directory owned by that user.
//!
//! ```no_run
//! use topomap_postgres::testing::TempServer;
//! let Some(server) = TempServer::start("example").unwrap() else {
//!     eprintln!("{}", topomap_postgres::testing::MISSING);
//!     return;
//! };
//! let url = server.url("floor2"); // postgresql://postgres@%2Ftmp%2F…/postgres?map=floor2
//! # let _ = url;
//! ```

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use topomap_traits::{Error, ErrorKind, Result};

/// What to tell a user whose machine has no PostgreSQL server binaries.
pub const MISSING: &str = "PostgreSQL server binaries (initdb, pg_ctl) not found: the PostgreSQL \
     tests are skipped. Install them (Debian/Ubuntu: `apt-get install postgresql`) to run them.";

/// Environment variable that makes a missing server a test failure instead of a skip (CI sets it:
/// there the server tests must run).
pub const REQUIRE: &str = "TOPOMAP_REQUIRE_POSTGRES";

/// The folder of `initdb` and `pg_ctl`, if the machine has them.
pub fn server_bindir() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            if dir.join("initdb").is_file() && dir.join("pg_ctl").is_file() {
                return Some(dir);
            }
        }
    }
    if let Ok(out) = Command::new("pg_config").arg("--bindir").output()
        && out.status.success()
    {
        let dir = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
        if dir.join("initdb").is_file() {
            return Some(dir);
        }
    }
    let mut versions: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .ok()?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let v: u32 = e.file_name().to_str()?.parse().ok()?;
            let bin = e.path().join("bin");
            bin.join("initdb").is_file().then_some((v, bin))
        })
        .collect();
    versions.sort();
    versions.pop().map(|(_, b)| b)
}

/// Whether this process runs as root.
fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// A running throwaway server (stopped and removed on drop).
#[derive(Debug)]
pub struct TempServer {
    dir: PathBuf,
    bindir: PathBuf,
    as_postgres: bool,
    options: String,
}

fn io(what: &str, e: impl std::fmt::Display) -> Error {
    Error::new(ErrorKind::Io, format!("test server: {what}: {e}"))
}

impl TempServer {
    /// Starts a server in a new temporary directory named after `tag`; `Ok(None)` when the
    /// machine has no server binaries ([`MISSING`] says what to install).
    ///
    /// Errors (`Io`): `initdb` or `pg_ctl` failed (the message holds their output).
    pub fn start(tag: &str) -> Result<Option<TempServer>> {
        Self::start_with(tag, "-F")
    }

    /// As [`start`](Self::start), with `options` for the server instead of `-F` (fsync off):
    /// e.g. `-c synchronous_commit=off` for a benchmark with fsync on whose commits survive a
    /// crash of the client but not a power loss, as SQLite's WAL with `synchronous=NORMAL`.
    pub fn start_with(tag: &str, options: &str) -> Result<Option<TempServer>> {
        let Some(bindir) = server_bindir() else {
            return Ok(None);
        };
        let dir = std::env::temp_dir().join(format!(
            "topomap-pg-{tag}-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0)
        ));
        std::fs::create_dir_all(&dir).map_err(|e| io("cannot create its directory", e))?;
        let as_postgres = is_root();
        let server = TempServer {
            dir,
            bindir,
            as_postgres,
            options: options.to_string(),
        };
        if as_postgres {
            let out = Command::new("chown")
                .args(["postgres:postgres", &server.dir.display().to_string()])
                .output()
                .map_err(|e| io("chown", e))?;
            check("chown postgres (does the user `postgres` exist?)", &out)?;
        }
        let data = server.data();
        let out = server.run(
            "initdb",
            &[
                "-D",
                &data,
                "-U",
                "postgres",
                "--auth=trust",
                "-E",
                "UTF8",
                "--no-sync",
                "--no-instructions",
            ],
        )?;
        check("initdb", &out)?;
        server.pg_ctl("start")?;
        Ok(Some(server))
    }

    fn data(&self) -> String {
        self.dir.join("data").display().to_string()
    }

    /// The directory of the server (its data, log and socket).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Runs a server binary, as `postgres` when this process is root.
    fn run(&self, program: &str, args: &[&str]) -> Result<Output> {
        let exe = self.bindir.join(program);
        let mut cmd = if self.as_postgres {
            let mut c = Command::new("runuser");
            c.args(["-u", "postgres", "--"]).arg(&exe);
            c
        } else {
            Command::new(&exe)
        };
        cmd.args(args)
            .current_dir(&self.dir)
            .output()
            .map_err(|e| io(&format!("cannot run {}", exe.display()), e))
    }

    /// `pg_ctl start|restart|stop` (waiting; fast shutdown), listening on the directory's Unix
    /// socket only, with the server options of [`start_with`](Self::start_with).
    fn pg_ctl(&self, action: &str) -> Result<()> {
        let data = self.data();
        let log = self.dir.join("log").display().to_string();
        let options = format!(
            "-k {} -c listen_addresses='' -c max_connections=60 {}",
            self.dir.display(),
            self.options
        );
        let mut args = vec!["-D", &data, "-l", &log, "-w", "-t", "60", "-m", "fast"];
        if action != "stop" {
            args.extend(["-o", &options]);
        }
        args.push(action);
        let out = self.run("pg_ctl", &args)?;
        check(&format!("pg_ctl {action}"), &out)
    }

    /// Restarts the server (fast shutdown: open connections are cut, as in a server crash seen
    /// from a client).
    pub fn restart(&self) -> Result<()> {
        self.pg_ctl("restart")
    }

    /// Stops the server (it can be started again with [`restart`](Self::restart)).
    pub fn stop(&self) -> Result<()> {
        self.pg_ctl("stop")
    }

    /// The URL of map `map` in the server's `postgres` database (the socket directory as a
    /// percent-encoded host).
    pub fn url(&self, map: &str) -> String {
        let host: String = self
            .dir
            .display()
            .to_string()
            .chars()
            .map(|c| match c {
                '/' => "%2F".to_string(),
                c if c.is_ascii_alphanumeric() || "-_.".contains(c) => c.to_string(),
                c => format!("%{:02X}", c as u32),
            })
            .collect();
        format!("postgresql://postgres@{host}/postgres?map={map}")
    }
}

impl Drop for TempServer {
    fn drop(&mut self) {
        let _ = self.pg_ctl("stop");
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn check(what: &str, out: &Output) -> Result<()> {
    if out.status.success() {
        return Ok(());
    }
    Err(io(
        what,
        format!(
            "{}{}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    ))
}
