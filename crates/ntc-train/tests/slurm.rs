//! `ntc batch --shard auto` on a real Slurm cluster: munged, slurmctld and slurmd started on
//! the machine that runs the test, with their configuration, key, state and logs in a temporary
//! folder (the daemons it started are stopped at the end). An array job of 4 shards
//! compresses 8 small generated materials; then a second submission is cancelled while its
//! slow material trains, and a rerun finishes only what was unfinished.
//!
//! Needs Debian's `slurm-wlm` and `munge` and root (the daemons run as root). Without them,
//! or when the cluster does not start, the test is reported as ignored, or fails when
//! `NTC_REQUIRE_SLURM=1` (`.ci/run` sets it).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use libtest_mimic::{Arguments, Failed, Trial};

/// A single-node cluster in `dir`.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    socket: PathBuf,
}

fn have(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn run(cmd: &mut Command) -> Result<String, String> {
    let o = cmd.output().map_err(|e| format!("{cmd:?}: {e}"))?;
    if !o.status.success() {
        return Err(format!(
            "{cmd:?}: {}\n{}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

/// Starts a daemon that forks into the background (its output is in its log file).
fn start_daemon(cmd: &mut Command) -> Result<(), String> {
    let status = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map_err(|e| format!("{cmd:?}: {e}"))?;
    if !status.success() {
        return Err(format!("{cmd:?}: {status}"));
    }
    Ok(())
}

impl Cluster {
    /// Whether a cluster can start here at all (what is missing, if not).
    fn prerequisites() -> Result<(), String> {
        let missing: Vec<&str> = [
            "munged",
            "slurmctld",
            "slurmd",
            "sbatch",
            "squeue",
            "scancel",
            "scontrol",
        ]
        .into_iter()
        .filter(|p| !have(p))
        .collect();
        if !missing.is_empty() {
            return Err(format!(
                "no {} (apt-get install slurm-wlm munge)",
                missing.join(", ")
            ));
        }
        let uid = run(Command::new("id").arg("-u"))?;
        if uid.trim() != "0" {
            return Err("the local Slurm daemons need root".into());
        }
        Ok(())
    }

    fn start(dir: &Path) -> Result<Cluster, String> {
        let io = |e: std::io::Error| e.to_string();
        for sub in ["state", "spool", "munge", "logs"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(io)?;
        }
        let key = dir.join("munge/munge.key");
        let mut bytes = vec![0u8; 1024];
        {
            use std::io::Read as _;
            std::fs::File::open("/dev/urandom")
                .and_then(|mut f| f.read_exact(&mut bytes))
                .map_err(io)?;
        }
        std::fs::write(&key, &bytes).map_err(io)?;
        {
            use std::os::unix::fs::PermissionsExt as _;
            std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).map_err(io)?;
        }
        let socket = dir.join("munge/munge.sock");
        // From here on, dropping it stops whatever was started.
        let cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
            socket: socket.clone(),
        };
        let p = |name: &str| dir.join(name).display().to_string();
        start_daemon(Command::new("munged").args([
            "--force",
            &format!("--socket={}", socket.display()),
            &format!("--key-file={}", key.display()),
            &format!("--log-file={}", p("munge/munged.log")),
            &format!("--pid-file={}", p("munge/munged.pid")),
            &format!("--seed-file={}", p("munge/munged.seed")),
        ]))?;
        // The short host name, as slurmd finds its node by it.
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").map_err(io)?;
        let host = host
            .trim()
            .split('.')
            .next()
            .unwrap_or("localhost")
            .to_string();
        // Ports of this process's own, away from a system cluster's 6817/6818.
        let port = 20000 + (std::process::id() % 10000) as u16 * 2;
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let text = format!(
            "ClusterName=ntctest\n\
             SlurmctldHost={host}(127.0.0.1)\n\
             SlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket={socket}\n\
             StateSaveLocation={state}\nSlurmdSpoolDir={spool}\n\
             SlurmctldPidFile={ctld_pid}\nSlurmdPidFile={d_pid}\n\
             SlurmctldLogFile={ctld_log}\nSlurmdLogFile={d_log}\n\
             SlurmctldPort={port}\nSlurmdPort={dport}\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             SelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
             MpiDefault=none\nReturnToService=2\nKillWait=5\n\
             JobCompType=jobcomp/none\nAccountingStorageType=accounting_storage/none\n\
             NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
             PartitionName=ntc Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
            socket = socket.display(),
            state = p("state"),
            spool = p("spool"),
            ctld_pid = p("slurmctld.pid"),
            d_pid = p("slurmd.pid"),
            ctld_log = p("slurmctld.log"),
            d_log = p("slurmd.log"),
            dport = port + 1,
        );
        std::fs::write(&cluster.conf, text).map_err(io)?;
        // -i: ignore state a previous cluster in this folder may have left.
        start_daemon(
            cluster
                .cmd("slurmctld")
                .args(["-i", "-f"])
                .arg(&cluster.conf),
        )
        .map_err(|e| format!("{e}; slurmctld.log:\n{}", cluster.log("slurmctld.log")))?;
        start_daemon(cluster.cmd("slurmd").arg("-f").arg(&cluster.conf))
            .map_err(|e| format!("{e}; slurmd.log:\n{}", cluster.log("slurmd.log")))?;
        let start = Instant::now();
        loop {
            let state = run(cluster.cmd("sinfo").args(["-h", "-o", "%T"])).unwrap_or_default();
            if state.trim() == "idle" {
                return Ok(cluster);
            }
            if start.elapsed() > Duration::from_secs(60) {
                return Err(format!(
                    "the node is {:?} after 60 s; slurmctld.log:\n{}\nslurmd.log:\n{}",
                    state.trim(),
                    cluster.log("slurmctld.log"),
                    cluster.log("slurmd.log")
                ));
            }
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }

    /// Submits `script` as an array of `tasks` (one CPU each), logs in `logs/<name>-<task>`;
    /// `wait`: until every task ended (polled: `sbatch --wait` backs off to half a minute).
    /// Returns the job id.
    fn submit(
        &self,
        script: &Path,
        tasks: u32,
        name: &str,
        env: &str,
        wait: bool,
    ) -> Result<String, String> {
        let log = self.dir.join(format!("logs/{name}-%a.txt"));
        let mut c = self.cmd("sbatch");
        c.args(["--parsable", &format!("--array=0-{}", tasks - 1)])
            .args(["--cpus-per-task=1", "--job-name", name])
            .arg(format!("--output={}", log.display()))
            .arg(format!("--export=ALL,{env}"));
        let out = run(c.arg(script))?;
        let id = out.trim().split(';').next().unwrap_or("").to_string();
        if wait {
            self.wait_gone(&id)?;
        }
        Ok(id)
    }

    fn task_log(&self, name: &str, task: u32) -> String {
        self.log(&format!("logs/{name}-{task}.txt"))
    }

    /// Waits until job `id` has left the queue.
    fn wait_gone(&self, id: &str) -> Result<(), String> {
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(120) {
            let q = run(self.cmd("squeue").args(["-h", "-j", id])).unwrap_or_default();
            if q.trim().is_empty() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(300));
        }
        Err(format!("job {id} still queued after 120 s"))
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = self.cmd("scontrol").arg("shutdown").output();
        let _ = Command::new("munged")
            .arg("--stop")
            .arg(format!("--socket={}", self.socket.display()))
            .output();
        // Whatever did not stop on its own.
        std::thread::sleep(Duration::from_millis(500));
        for pid_file in ["slurmctld.pid", "slurmd.pid", "munge/munged.pid"] {
            if let Ok(pid) = std::fs::read_to_string(self.dir.join(pid_file)) {
                let _ = Command::new("kill").arg(pid.trim()).output();
            }
        }
    }
}

/// Material `i`: a 16x16 colour and roughness pair, different for every `i`.
fn write_material(dir: &Path, i: u32) -> Result<(), Failed> {
    std::fs::create_dir_all(dir)?;
    let colour = image::RgbImage::from_fn(16, 16, |x, y| {
        image::Rgb([(x * 16) as u8, (y * 16) as u8, (i * 30) as u8])
    });
    colour.save(dir.join(format!("M{i}_color.png")))?;
    let rough = image::GrayImage::from_fn(16, 16, |x, y| image::Luma([((x + y + i) * 8) as u8]));
    rough.save(dir.join(format!("M{i}_roughness.png")))?;
    Ok(())
}

/// Every `.json` record in `dir` and its bytes, by name.
fn records(dir: &Path) -> Result<Vec<(String, Vec<u8>)>, Failed> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir)? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if let Some(stem) = name.strip_suffix(".json")
            && stem != "summary"
        {
            v.push((stem.to_string(), std::fs::read(dir.join(&name))?));
        }
    }
    v.sort();
    Ok(v)
}

fn field(record: &[u8], key: &str) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_slice(record).expect("a JSON record");
    v[key].clone()
}

/// The test's folder: the cluster's files, the libraries, the outputs.
fn test_dir() -> PathBuf {
    std::env::temp_dir().join(format!("ntc-slurm-{}", std::process::id()))
}

/// A fresh test folder and a cluster started in it.
fn start_cluster() -> Result<Cluster, String> {
    Cluster::prerequisites()?;
    let dir = test_dir();
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    Cluster::start(&dir.join("cluster"))
}

fn array_job_shards_resumes_after_a_kill(cluster: Cluster) -> Result<(), Failed> {
    let dir = test_dir();
    let lib = dir.join("lib");
    for i in 0..8 {
        write_material(&lib.join(format!("m{i}")), i)?;
    }
    let script = dir.join("job.sh");
    std::fs::write(
        &script,
        "#!/bin/sh\nexec \"$NTC\" batch \"$LIB\" -o \"$OUT\" --shard auto --steps 30 --batch 256 --threads 1\n",
    )?;
    let ntc = env!("CARGO_BIN_EXE_ntc");
    let out = dir.join("out");
    let env =
        |lib: &Path, out: &Path| format!("NTC={ntc},LIB={},OUT={}", lib.display(), out.display());

    // 1. Four shards over eight materials: every output once, from its shard.
    let t = Instant::now();
    cluster.submit(&script, 4, "first", &env(&lib, &out), true)?;
    eprintln!(
        "array of 4 over 8 materials: {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let first = records(&out)?;
    let names: Vec<&str> = first.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["m0", "m1", "m2", "m3", "m4", "m5", "m6", "m7"]);
    for (i, (name, r)) in first.iter().enumerate() {
        assert_eq!(
            field(r, "status"),
            "ok",
            "{name}: {}",
            String::from_utf8_lossy(r)
        );
        assert_eq!(field(r, "shard"), format!("{}/4", i % 4).as_str(), "{name}");
        assert!(out.join(format!("{name}.ntc")).is_file(), "{name}.ntc");
    }
    let o = Command::new(ntc)
        .args(["batch", "--summarize", "-o"])
        .arg(&out)
        .output()?;
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json"))?)?;
    assert_eq!(summary["materials"], 8);
    assert_eq!(summary["ok"], 8);

    // 2. A library whose first material trains for a while: cancel its task (shard 0: m0,
    // then m4) once m0's first training line is in the log.
    let list = dir.join("slow.toml");
    let mut text = String::new();
    for i in 0..8 {
        text.push_str(&format!("[[material]]\ninput = \"lib/m{i}\"\n"));
        if i == 0 {
            text.push_str("steps = 100000000\ntime_budget = 8\n");
        }
    }
    std::fs::write(&list, text)?;
    let out2 = dir.join("out2");
    let id = cluster.submit(&script, 4, "slow", &env(&list, &out2), false)?;
    let start = Instant::now();
    while !cluster.task_log("slow", 0).contains("m0: step") {
        if start.elapsed() > Duration::from_secs(60) {
            return Err(format!(
                "no training line from m0 in 60 s: {}",
                cluster.task_log("slow", 0)
            )
            .into());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!(
        "m0 training after {:.1} s: cancelling task 0",
        start.elapsed().as_secs_f64()
    );
    run(cluster.cmd("scancel").arg(format!("{id}_0")))?;
    cluster.wait_gone(&id)?;
    eprintln!(
        "second array gone after {:.1} s",
        start.elapsed().as_secs_f64()
    );
    let after_kill = records(&out2)?;
    let names: Vec<&str> = after_kill.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        ["m1", "m2", "m3", "m5", "m6", "m7"],
        "shard 0 was cancelled"
    );
    let leftovers: Vec<String> = std::fs::read_dir(&out2)?
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect::<Result<_, _>>()?;
    assert!(
        leftovers
            .iter()
            .all(|f| !f.starts_with("m0.") && !f.starts_with("m4.") && !f.starts_with('.')),
        "the cancelled task left {leftovers:?}"
    );

    // 3. The rerun makes m0 and m4 and leaves the six finished records as they were.
    let t = Instant::now();
    cluster.submit(&script, 4, "rerun", &env(&list, &out2), true)?;
    eprintln!("rerun: {:.1} s", t.elapsed().as_secs_f64());
    let rerun = records(&out2)?;
    assert_eq!(rerun.len(), 8);
    for (name, bytes) in &after_kill {
        let now = &rerun
            .iter()
            .find(|(n, _)| n == name)
            .expect("still there")
            .1;
        assert_eq!(now, bytes, "{name} was made again");
    }
    let logs: String = (0..4).map(|t| cluster.task_log("rerun", t)).collect();
    assert_eq!(logs.matches("up to date, skipped").count(), 6, "{logs}");
    for name in ["m0", "m4"] {
        let r = &rerun.iter().find(|(n, _)| n == name).expect("made").1;
        assert_eq!(field(r, "status"), "ok", "{name}");
    }
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn main() {
    let args = Arguments::from_args();
    let required = std::env::var("NTC_REQUIRE_SLURM").is_ok_and(|v| v == "1");
    let name = "array_job_shards_resumes_after_a_kill";
    // The cluster starts before the test is made, so that a cluster that cannot start is
    // reported as skipped (unless required); not to list the tests.
    let cluster = if args.list {
        Err("not started to list the tests".to_string())
    } else {
        start_cluster()
    };
    let trial = match cluster {
        Ok(cluster) => Trial::test(name, move || array_job_shards_resumes_after_a_kill(cluster)),
        Err(e) => {
            if !args.list {
                eprintln!(
                    "{e}: the Slurm test {}",
                    if required {
                        "fails (NTC_REQUIRE_SLURM=1)"
                    } else {
                        "is skipped (ignored)"
                    }
                );
            }
            let t = Trial::test(name, move || Err(format!("no local Slurm: {e}").into()));
            if required {
                t
            } else {
                t.with_ignored_flag(true)
            }
        }
    };
    libtest_mimic::run(&args, vec![trial]).exit();
}
