//! Two "hosts" on one machine: network namespaces joined by a veth pair.
//! Creating them needs root (CI runs as root); without it the tests fail
//! with a message that says so, rather than pass silently.

use std::process::Command;

/// Network namespaces `a` and `b`, with `a` at `address_a` and `b` at
/// `address_b` on a veth link. Removed when dropped.
pub struct NamespacePair {
    pub a: String,
    pub b: String,
    pub address_a: String,
    pub address_b: String,
    pub veth_a: String,
}

/// An `ip` command that could not run or failed, with its arguments.
#[derive(Debug, thiserror::Error)]
pub enum IpError {
    #[error("cannot run ip (iproute2): {0}")]
    Spawn(std::io::Error),
    #[error("ip {args} failed: {stderr}")]
    Failed { args: String, stderr: String },
}

fn ip(args: &[&str]) -> Result<(), IpError> {
    let output = Command::new("ip")
        .args(args)
        .output()
        .map_err(IpError::Spawn)?;
    if output.status.success() {
        Ok(())
    } else {
        Err(IpError::Failed {
            args: args.join(" "),
            stderr: String::from_utf8_lossy(&output.stderr).trim().to_owned(),
        })
    }
}

impl NamespacePair {
    /// Creates the pair; `tag` (a few characters) keeps parallel tests apart.
    pub fn new(tag: &str, subnet: u8) -> Self {
        Self::try_new(tag, subnet).unwrap_or_else(|e| {
            panic!("cannot create the two-host network namespaces (run as root with iproute2 installed): {e}")
        })
    }

    fn try_new(tag: &str, subnet: u8) -> Result<Self, IpError> {
        let id = std::process::id() % 10_000;
        let pair = Self {
            a: format!("cis{tag}{id}a"),
            b: format!("cis{tag}{id}b"),
            address_a: format!("10.{subnet}.{}.1", id % 250),
            address_b: format!("10.{subnet}.{}.2", id % 250),
            veth_a: format!("v{tag}{id}a"),
        };
        let veth_b = format!("v{tag}{id}b");
        ip(&["netns", "add", &pair.a])?;
        ip(&["netns", "add", &pair.b])?;
        ip(&[
            "link",
            "add",
            &pair.veth_a,
            "type",
            "veth",
            "peer",
            "name",
            &veth_b,
        ])?;
        ip(&["link", "set", &pair.veth_a, "netns", &pair.a])?;
        ip(&["link", "set", &veth_b, "netns", &pair.b])?;
        ip(&[
            "-n",
            &pair.a,
            "addr",
            "add",
            &format!("{}/24", pair.address_a),
            "dev",
            &pair.veth_a,
        ])?;
        ip(&[
            "-n",
            &pair.b,
            "addr",
            "add",
            &format!("{}/24", pair.address_b),
            "dev",
            &veth_b,
        ])?;
        for (ns, dev) in [(&pair.a, pair.veth_a.as_str()), (&pair.b, veth_b.as_str())] {
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(pair)
    }

    /// A command run inside namespace `ns` (one of `a`, `b`).
    pub fn command_in(&self, ns: &str, program: &std::path::Path) -> Command {
        let mut command = Command::new("ip");
        command.args(["netns", "exec", ns]).arg(program);
        command
    }

    /// Takes the link down (`up = false`) or up, on host a's side.
    pub fn set_link(&self, up: bool) -> Result<(), IpError> {
        ip(&[
            "-n",
            &self.a,
            "link",
            "set",
            &self.veth_a,
            if up { "up" } else { "down" },
        ])
    }
}

impl Drop for NamespacePair {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.a]);
        let _ = ip(&["netns", "del", &self.b]);
    }
}

/// Several hosts on one LAN: a network namespace each, joined by a Linux
/// bridge in a namespace of its own (the switch). Removed when dropped.
pub struct Lan {
    switch: String,
    hosts: Vec<(String, String)>,
}

impl Lan {
    /// One host per name, at 10.`subnet`.x.1, .2, ... in the order given;
    /// `tag` (a few characters) keeps parallel tests apart.
    pub fn new(tag: &str, subnet: u8, names: &[&str]) -> Self {
        Self::try_new(tag, subnet, names).unwrap_or_else(|e| {
            panic!("cannot create the LAN's network namespaces (run as root with iproute2 installed): {e}")
        })
    }

    fn try_new(tag: &str, subnet: u8, names: &[&str]) -> Result<Self, IpError> {
        let id = std::process::id() % 10_000;
        let mut lan = Self {
            switch: format!("cis{tag}{id}sw"),
            hosts: Vec::new(),
        };
        ip(&["netns", "add", &lan.switch])?;
        ip(&["-n", &lan.switch, "link", "add", "br0", "type", "bridge"])?;
        ip(&["-n", &lan.switch, "link", "set", "br0", "up"])?;
        for (i, name) in names.iter().enumerate() {
            let ns = format!("cis{tag}{id}{name}");
            let address = format!("10.{subnet}.{}.{}", id % 250, i + 1);
            let (host_end, switch_end) = (format!("v{tag}{id}h{i}"), format!("v{tag}{id}s{i}"));
            ip(&["netns", "add", &ns])?;
            lan.hosts.push((ns.clone(), address.clone()));
            ip(&[
                "link",
                "add",
                &host_end,
                "type",
                "veth",
                "peer",
                "name",
                &switch_end,
            ])?;
            ip(&["link", "set", &host_end, "netns", &ns])?;
            ip(&["link", "set", &switch_end, "netns", &lan.switch])?;
            ip(&[
                "-n",
                &lan.switch,
                "link",
                "set",
                &switch_end,
                "master",
                "br0",
            ])?;
            ip(&["-n", &lan.switch, "link", "set", &switch_end, "up"])?;
            ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("{address}/24"),
                "dev",
                &host_end,
            ])?;
            ip(&["-n", &ns, "link", "set", &host_end, "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
        }
        Ok(lan)
    }

    /// The namespace and address of host `index` (the order given to `new`).
    pub fn host(&self, index: usize) -> (&str, &str) {
        let (ns, address) = &self.hosts[index];
        (ns, address)
    }

    /// A command run inside the namespace of host `index`.
    pub fn command_in(&self, index: usize, program: &std::path::Path) -> Command {
        let mut command = Command::new("ip");
        command
            .args(["netns", "exec", self.host(index).0])
            .arg(program);
        command
    }
}

impl Drop for Lan {
    fn drop(&mut self) {
        for (ns, _) in &self.hosts {
            let _ = ip(&["netns", "del", ns]);
        }
        let _ = ip(&["netns", "del", &self.switch]);
    }
}
