//! Harness for the multi-process tests: builds the real binaries once, runs
//! them in a namespace of their own (so tests can run in parallel), and
//! collects what they wrote. No stand-ins: real iceoryx2, real IPOPT.

pub mod certs;
pub mod fault;
pub mod netns;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;

/// Tests that talk to the processes themselves select the iceoryx2
/// namespace through the process-wide `CIS_IPC_NAMESPACE`; they hold this
/// lock while they do, so that tests in one binary do not swap it under
/// each other.
pub fn namespace_lock(namespace: &str) -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let guard = LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    std::env::set_var(cis_transport::services::NAMESPACE_ENV, namespace);
    guard
}

/// Directory of the release binaries (beside this test's executable).
pub fn bin_dir() -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            // `cargo test` builds only this package's targets; build the processes.
            let status = Command::new(env!("CARGO"))
                // The whole workspace, as `cargo test --workspace` resolves its
                // features, so the binaries reuse that build's artifacts.
                .args(["build", "--release", "--quiet", "--workspace", "--bins"])
                // Cargo sets it for this test; ring's build script tracks it,
                // so passing it on rebuilt ring and zenoh on every run.
                .env_remove("CARGO_MANIFEST_DIR")
                .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
                .status()
                .expect("run cargo build");
            assert!(status.success(), "building the process binaries failed");
            let exe = std::env::current_exe().expect("test executable path");
            exe.parent()
                .and_then(Path::parent)
                .expect("target/release")
                .to_path_buf()
        })
        .clone()
}

/// How long [`Processes::stop`] waits after SIGTERM before it kills.
const STOP_GRACE: std::time::Duration = std::time::Duration::from_secs(10);

/// The processes of one run; killed when dropped.
pub struct Processes {
    children: Vec<(String, Child)>,
    pub namespace: String,
    pub dir: PathBuf,
}

impl Processes {
    pub fn new(name: &str) -> Self {
        let namespace = format!("test-{name}-{}", std::process::id());
        let dir = std::env::temp_dir().join(&namespace);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        Self {
            children: Vec::new(),
            namespace,
            dir,
        }
    }

    pub fn command(&self, binary: &str) -> Command {
        let mut command = Command::new(bin_dir().join(binary));
        command
            .env("CIS_IPC_NAMESPACE", &self.namespace)
            .env("RUST_LOG", "warn")
            .current_dir(&self.dir);
        command
    }

    /// Like [`Processes::command`], run inside network namespace `ns`.
    pub fn command_in(&self, hosts: &netns::NamespacePair, ns: &str, binary: &str) -> Command {
        let mut command = hosts.command_in(ns, &bin_dir().join(binary));
        command
            .env("CIS_IPC_NAMESPACE", &self.namespace)
            .env("RUST_LOG", "warn")
            .current_dir(&self.dir);
        command
    }

    /// Like [`Processes::command`], run on host `host` of `lan`.
    pub fn command_on(&self, lan: &netns::Lan, host: usize, binary: &str) -> Command {
        let mut command = lan.command_in(host, &bin_dir().join(binary));
        command
            .env("CIS_IPC_NAMESPACE", &self.namespace)
            .env("RUST_LOG", "warn")
            .current_dir(&self.dir);
        command
    }

    /// Starts a background process, its stderr in `<name>.log`.
    pub fn spawn(&mut self, name: &str, mut command: Command) {
        let log = std::fs::File::create(self.dir.join(format!("{name}.log"))).expect("log file");
        let child = command
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        self.children.push((name.to_owned(), child));
    }

    /// Whether the named background process is still running.
    pub fn running(&mut self, name: &str) -> bool {
        self.children
            .iter_mut()
            .any(|(n, child)| n == name && matches!(child.try_wait(), Ok(None)))
    }

    /// The process id of the named background process.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.children
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, child)| child.id())
    }

    /// kill -9 of the named background process.
    pub fn kill(&mut self, name: &str) {
        if let Some(index) = self.children.iter().position(|(n, _)| n == name) {
            let (_, mut child) = self.children.remove(index);
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Asks every background process to stop (SIGTERM) and waits.
    pub fn stop(&mut self) {
        for (_, child) in &self.children {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
        }
        // A SIGTERM can be lost in iceoryx2 0.10's WaitSet (the flag is
        // checked, then it blocks): a process still running after the grace
        // period is killed, so a test never hangs on its own clean-up.
        let deadline = std::time::Instant::now() + STOP_GRACE;
        for (name, child) in &mut self.children {
            while matches!(child.try_wait(), Ok(None)) && std::time::Instant::now() < deadline {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            if matches!(child.try_wait(), Ok(None)) {
                eprintln!("{name} ignored SIGTERM for {STOP_GRACE:?}: killed");
                let _ = child.kill();
            }
            let _ = child.wait();
        }
        self.children.clear();
    }

    /// Sends SIGINT to every background process (as Ctrl-C does) and
    /// returns their exit codes.
    pub fn interrupt(&mut self) -> Vec<(String, Option<i32>)> {
        for (_, child) in &self.children {
            let _ = Command::new("kill")
                .args(["-INT", &child.id().to_string()])
                .status();
        }
        let codes = self
            .children
            .iter_mut()
            .map(|(name, child)| (name.clone(), child.wait().ok().and_then(|s| s.code())))
            .collect();
        self.children.clear();
        codes
    }

    pub fn read(&self, file: &str) -> String {
        std::fs::read_to_string(self.dir.join(file)).unwrap_or_default()
    }

    /// Starts perception-stub ("perception") and the planner ("planner",
    /// with `planner_args`) in the background.
    pub fn spawn_perception_and_planner(&mut self, planner_args: &[&str]) {
        self.spawn("perception", self.command("perception-stub"));
        let mut command = self.command("planner");
        command.args(planner_args);
        self.spawn("planner", command);
    }

    /// vehicle-sim in real time for `run_s` seconds, writing `out`, started
    /// once the planner and perception-stub are connected; output piped.
    pub fn realtime_sim(&self, run_s: &str, out: &str) -> Command {
        let mut command = self.command("vehicle-sim");
        command
            .args([
                "--run",
                run_s,
                "--out",
                out,
                "--wait-for",
                "planner,perception-stub",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        command
    }

    /// The planner's audit file so far, one JSON value per line.
    pub fn audit(&self, file: &str) -> Vec<serde_json::Value> {
        self.read(file)
            .lines()
            .map(|l| serde_json::from_str(l).expect("audit line is JSON"))
            .collect()
    }

    /// Waits (polling the file, bounded at 30 s) until the audit `file` holds
    /// `plans` verified plans.
    pub fn wait_for_plans(&self, file: &str, plans: usize) {
        let started = std::time::Instant::now();
        while self
            .audit(file)
            .iter()
            .filter(|l| l["kind"] == "plan")
            .count()
            < plans
        {
            assert!(
                started.elapsed() < std::time::Duration::from_secs(30),
                "the planner never produced {plans} plans"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

/// Every audit line commands a verified plan, the previous plan shifted,
/// the flagged fallback, a recovery, braking or cruise: never an
/// unverified plan.
pub fn assert_only_verified_plans<'a>(lines: impl IntoIterator<Item = &'a serde_json::Value>) {
    for line in lines {
        let kind = line["kind"].as_str().unwrap_or_default();
        assert!(
            ["plan", "shifted", "fallback", "cruise", "recovery", "brake"].contains(&kind),
            "{line}"
        );
        if kind == "plan" {
            assert_eq!(line["feasible"], true, "{line}");
        }
    }
}

impl Drop for Processes {
    fn drop(&mut self) {
        for (_, child) in &mut self.children {
            let _ = child.kill();
            let _ = child.wait();
        }
        // Keep the logs of a failed test for diagnosis.
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// What a closed-loop run produced.
pub struct Outcome {
    pub sim_exit: Option<i32>,
    pub sim_stdout: String,
    pub trajectory: serde_json::Value,
    pub audit: Vec<serde_json::Value>,
    pub processes: Processes,
}

/// Runs perception-stub, planner and vehicle-sim to the end of the sim's run.
pub fn closed_loop(name: &str, perception: &[&str], planner: &[&str], sim: &[&str]) -> Outcome {
    let mut processes = Processes::new(name);
    let mut command = processes.command("perception-stub");
    command.args(perception);
    processes.spawn("perception", command);
    let mut command = processes.command("planner");
    command.args(["--audit", "audit.jsonl"]).args(planner);
    processes.spawn("planner", command);
    let output = processes
        .command("vehicle-sim")
        .args(["--out", "trajectory.json"])
        .args(sim)
        .stderr(Stdio::piped())
        .output()
        .expect("run vehicle-sim");
    processes.stop();
    let trajectory =
        serde_json::from_str(&processes.read("trajectory.json")).unwrap_or(serde_json::Value::Null);
    let audit = processes
        .read("audit.jsonl")
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    Outcome {
        sim_exit: output.status.code(),
        sim_stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        trajectory,
        audit,
        processes,
    }
}

/// The repository's root (this crate's parent).
pub fn repo() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The virtual environment's python (deploy/python/setup.sh, idempotent).
pub fn python() -> PathBuf {
    let output = Command::new("bash")
        .arg(repo().join("deploy/python/setup.sh"))
        .stderr(Stdio::inherit())
        .output()
        .expect("run deploy/python/setup.sh");
    assert!(
        output.status.success(),
        "deploy/python/setup.sh failed: python3 with venv and pip, and the package \
         registry, are needed"
    );
    PathBuf::from(String::from_utf8(output.stdout).expect("a path").trim())
}

/// The directory of zenohd and its plugins (`deploy/zenohd.sh`, which
/// builds them once at the workspace's zenoh version and is idempotent).
pub fn zenohd_dir() -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            let output = Command::new("bash")
                .arg(repo().join("deploy/zenohd.sh"))
                .stderr(Stdio::inherit())
                .output()
                .expect("run deploy/zenohd.sh");
            assert!(
                output.status.success(),
                "deploy/zenohd.sh failed: it builds zenohd and its plugins with cargo"
            );
            PathBuf::from(String::from_utf8(output.stdout).expect("a path").trim())
        })
        .clone()
}

/// A loopback TCP port free at the time of the call.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

/// The middle of the rear of a Foxglove `CubePrimitive` (JSON) lying flat,
/// [x, y] m: its centre less half its length along its yaw. The monitor
/// draws the obstacle's cube from the tracked rear, so this recovers it.
pub fn cube_rear_m(cube: &serde_json::Value) -> [f64; 2] {
    let number = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("a number: {cube}"));
    let (position, q) = (&cube["pose"]["position"], &cube["pose"]["orientation"]);
    assert!(
        number(&q["x"]) == 0.0 && number(&q["y"]) == 0.0,
        "a cube turned about z only: {cube}"
    );
    let yaw_rad = 2.0 * number(&q["z"]).atan2(number(&q["w"]));
    let half_m = 0.5 * number(&cube["size"]["x"]);
    [
        number(&position["x"]) - half_m * yaw_rad.cos(),
        number(&position["y"]) - half_m * yaw_rad.sin(),
    ]
}
