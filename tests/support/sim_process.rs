//! `tendon sim --link` as a child process for the pty suites: started on a scenario,
//! awaited until its link exists, stopped with SIGINT (and killed if a test fails
//! before it stops it).

use crate::support::paths::repo_path;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

pub struct SimProcess {
    child: Child,
    dir: PathBuf,
    pub link: PathBuf,
    stderr_path: PathBuf,
    stopped: bool,
    /// A scenario written for this process, removed with it.
    scenario_copy: Option<PathBuf>,
}

impl SimProcess {
    /// Starts `tendon sim --link <tmp>/bus --scenario <scenario>` and waits for the link.
    pub fn start(tag: &str, scenario: &str, extra: &[&str]) -> SimProcess {
        let path = repo_path(scenario);
        let mut args = vec!["--scenario", path.to_str().unwrap()];
        args.extend_from_slice(extra);
        SimProcess::start_with(tag, &args)
    }

    /// Starts `tendon sim --link <tmp>/bus --scenario <path>` (any path) and waits for the link.
    pub fn start_path(tag: &str, scenario: &Path, extra: &[&str]) -> SimProcess {
        let mut args = vec!["--scenario", scenario.to_str().unwrap()];
        args.extend_from_slice(extra);
        SimProcess::start_with(tag, &args)
    }

    /// Starts `tendon sim` on a shipped scenario with its spools powered on at angle 0
    /// rather than near taut: well slack, so that the bus suites' arbitrary goals move them
    /// freely.
    pub fn start_slack(tag: &str, scenario: &str) -> SimProcess {
        let mut loaded = tendon::sim::Scenario::load(&repo_path(scenario)).unwrap();
        if let Some(plant) = loaded.plant.as_mut() {
            plant.power_on_short_of_taut_mm = None;
        }
        let path = std::env::temp_dir().join(format!("tendon-{tag}-{}.ron", std::process::id()));
        std::fs::write(&path, ron::ser::to_string_pretty(&loaded, Default::default()).unwrap()).unwrap();
        let mut sim = SimProcess::start_path(tag, &path, &[]);
        sim.scenario_copy = Some(path);
        sim
    }

    /// Starts `tendon sim --link <tmp>/bus ARGS` (no `--scenario`: its built-in one) and
    /// waits for the link.
    pub fn start_with(tag: &str, args: &[&str]) -> SimProcess {
        let dir = std::env::temp_dir().join(format!("tendon-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("bus");
        let stderr_path = dir.join("sim.stderr");
        let stderr = std::fs::File::create(&stderr_path).unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_tendon"))
            .args(["sim", "--link"])
            .arg(&link)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .expect("spawn tendon sim");
        let mut sim = SimProcess { child, dir, link, stderr_path, stopped: false, scenario_copy: None };
        sim.wait_for_link();
        sim
    }

    fn wait_for_link(&mut self) {
        for _ in 0..400 {
            if std::fs::symlink_metadata(&self.link).is_ok() {
                return;
            }
            if let Some(status) = self.child.try_wait().unwrap() {
                panic!("tendon sim exited early ({status}): {}", self.stderr());
            }
            std::thread::sleep(Duration::from_millis(25));
        }
        panic!("{} never appeared: {}", self.link.display(), self.stderr());
    }

    pub fn link_str(&self) -> &str {
        self.link.to_str().unwrap()
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    /// SIGINT, then the exit status; panics if it does not stop within 10 s.
    pub fn interrupt(&mut self) -> ExitStatus {
        // SAFETY: kill(2) of our own child process by its ID.
        assert_eq!(unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGINT) }, 0);
        for _ in 0..400 {
            if let Some(status) = self.child.try_wait().unwrap() {
                self.stopped = true;
                return status;
            }
            std::thread::sleep(Duration::from_millis(25));
        }
        panic!("tendon sim did not stop on SIGINT: {}", self.stderr());
    }
}

impl SimProcess {
    /// SIGKILL, as a crash or a pulled cable would end it; waits for it to be gone.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.stopped = true;
    }
}

impl Drop for SimProcess {
    fn drop(&mut self) {
        if !self.stopped {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
        if let Some(path) = &self.scenario_copy {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// Runs the built `tendon` with `args`: (success, stdout, stderr).
pub fn tendon(args: &[&str]) -> (bool, String, String) {
    let (code, out, err) = tendon_exit(args);
    (code == Some(0), out, err)
}

/// Runs the built `tendon` with `args`: (exit status, stdout, stderr); the status is
/// `None` when a signal ended it.
pub fn tendon_exit(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tendon")).args(args).output().expect("run tendon");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Why the manufacturer's Python SDK cannot run here, if it cannot.
pub fn sdk_missing() -> Option<String> {
    match Command::new("python3").args(["-c", "import dynamixel_sdk"]).stdout(Stdio::null()).output() {
        Err(e) => Some(format!("python3 not runnable: {e}")),
        Ok(out) if !out.status.success() => Some(format!(
            "python3 cannot import dynamixel_sdk: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )),
        Ok(_) => None,
    }
}

/// True when `test` must be skipped for want of the SDK: loudly, and never in CI
/// (scripts/test.sh installs it; a bare `cargo test` may not have it).
pub fn skip_without_sdk(test: &str) -> bool {
    let Some(why) = sdk_missing() else { return false };
    assert!(std::env::var_os("CI").is_none(), "CI must run {test}: {why}");
    eprintln!("\n*** SKIPPED {test}: {why}; pip install -r tests/python/requirements.txt ***\n");
    true
}

/// Runs a Python SDK client script from tests/python on the link; its JSON output.
pub fn run_sdk_script(script: &str, sim: &SimProcess, args: &[&str]) -> serde_json::Value {
    let out = Command::new("python3")
        .arg(repo_path(&format!("tests/python/{script}")))
        .arg(sim.link_str())
        .args(args)
        .output()
        .expect("run python3");
    assert!(out.status.success(), "{script} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("the SDK client prints JSON")
}
