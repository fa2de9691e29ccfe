//! `cargo xtask dist`: release packages of both binaries in `target/dist/`.
//!
//! - `glperf-agent_VERSION-REV_ARCH.deb`, `glperf-server_VERSION-REV_ARCH.deb`: built with
//!   `dpkg-deb --build --root-owner-group` from trees staged here (in `target/dist-stage/`),
//!   their `libc6`/`libgcc-s1` dependencies computed by `dpkg-shlibdeps` (`dpkg-dev`).
//! - `glperf-agent-VERSION-x86_64-linux.tar.gz`, `glperf-server-…`: the binary, the README and
//!   the licences (the server's also its unit and settings file), for other distributions.
//! - `SHA256SUMS`, in `sha256sum --check` format.
//!
//! The packages' files (unit, settings, maintainer scripts, copyright) live in `packaging/`
//! and are compiled into this program. Both binaries embed everything they read (shaders,
//! textures, pages, migrations), so a package is the binary plus those files.

use anyhow::{bail, ensure, Context, Result};
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The Debian revision of the packages: the `1` of `0.1.0-1`.
pub const REVISION: &str = "1";

const MAINTAINER: &str = "glperf developers <glperf@users.noreply.invalid>";

const UNIT: &str = include_str!("../../packaging/glperf-server.service");
const SERVER_ENV: &str = include_str!("../../packaging/server.env");
const POSTINST: &str = include_str!("../../packaging/glperf-server.postinst");
const PRERM: &str = include_str!("../../packaging/glperf-server.prerm");
const POSTRM: &str = include_str!("../../packaging/glperf-server.postrm");
const COPYRIGHT: &str = include_str!("../../packaging/copyright");

/// Where the unit and the settings file are installed.
pub const UNIT_PATH: &str = "lib/systemd/system/glperf-server.service";
pub const SERVER_ENV_PATH: &str = "etc/glperf/server.env";

/// One file of a package, at `path` below the package root.
struct File {
    path: String,
    content: Content,
    mode: u32,
}

enum Content {
    Bytes(Vec<u8>),
    /// A release binary, copied without its debug sections.
    Binary(PathBuf),
}

/// What differs between the two packages.
struct Package {
    name: &'static str,
    section: &'static str,
    /// Beside what `dpkg-shlibdeps` finds.
    depends: &'static [&'static str],
    recommends: &'static [&'static str],
    summary: &'static str,
    description: &'static str,
    files: Vec<File>,
    conffiles: &'static [&'static str],
    scripts: &'static [(&'static str, &'static str)],
}

fn packages(bin_dir: &Path, readme_gz: &[u8]) -> Vec<Package> {
    let doc = |pkg: &str| {
        vec![
            File {
                path: format!("usr/share/doc/{pkg}/copyright"),
                content: Content::Bytes(COPYRIGHT.into()),
                mode: 0o644,
            },
            File {
                path: format!("usr/share/doc/{pkg}/README.md.gz"),
                content: Content::Bytes(readme_gz.to_vec()),
                mode: 0o644,
            },
        ]
    };
    let bin = |name: &str| File {
        path: format!("usr/bin/{name}"),
        content: Content::Binary(bin_dir.join(name)),
        mode: 0o755,
    };
    let mut agent_files = vec![bin("glperf-agent")];
    agent_files.extend(doc("glperf-agent"));
    let mut server_files = vec![
        bin("glperf-server"),
        File {
            path: UNIT_PATH.into(),
            content: Content::Bytes(UNIT.into()),
            mode: 0o644,
        },
        // Root only: it may hold tokens and a database password, and systemd reads it as root.
        File {
            path: SERVER_ENV_PATH.into(),
            content: Content::Bytes(SERVER_ENV.into()),
            mode: 0o600,
        },
    ];
    server_files.extend(doc("glperf-server"));
    vec![
        Package {
            name: "glperf-agent",
            section: "graphics",
            // The agent opens libEGL.so.1 at run time (glutin loads it), so dpkg-shlibdeps
            // cannot see it: libglvnd's libEGL, a vendor EGL behind it (Mesa's, or NVIDIA's,
            // which provides libegl-vendor too), and a driver for Mesa's EGL to load (its DRI
            // drivers, llvmpipe included) unless NVIDIA's EGL is there instead.
            depends: &[
                "libegl1",
                "libegl-mesa0 | libegl-vendor",
                "libgl1-mesa-dri | libegl-nvidia0",
            ],
            summary: "OpenGL benchmark agent: renders the glperf scenes headless and measures them",
            description: "glperf-agent renders the five glperf OpenGL 3.3 scenes headless (EGL,\n\
                          no window or display server), measures their frame times until the\n\
                          confidence interval is tight, checks the images and submits the run\n\
                          to a glperf results server.",
            files: agent_files,
            recommends: &[],
            conffiles: &[],
            scripts: &[],
        },
        Package {
            name: "glperf-server",
            section: "net",
            depends: &["adduser | passwd"],
            // pci.ids, for the names of the GPUs' PCI ids (`--pci-ids`).
            recommends: &["hwdata"],
            summary: "glperf results server: stores benchmark runs, serves tables and charts",
            description: "glperf-server takes the runs of glperf-agent over HTTP, stores them in\n\
                          SQLite or PostgreSQL and serves comparison tables, charts and a REST\n\
                          API. The package installs a systemd unit (not enabled: `systemctl\n\
                          enable --now glperf-server`), its settings in /etc/glperf/server.env\n\
                          and a `glperf` system user; the database lives in /var/lib/glperf.",
            files: server_files,
            conffiles: &["/etc/glperf/server.env"],
            scripts: &[("postinst", POSTINST), ("prerm", PRERM), ("postrm", POSTRM)],
        },
    ]
}

/// Debian's name of a Rust target architecture.
pub fn deb_arch(rust_arch: &str) -> Option<&'static str> {
    Some(match rust_arch {
        "x86_64" => "amd64",
        "aarch64" => "arm64",
        "x86" => "i386",
        "arm" => "armhf",
        "riscv64" => "riscv64",
        "powerpc64" => "ppc64el",
        "s390x" => "s390x",
        _ => return None,
    })
}

/// The fields of a `DEBIAN/control`.
pub struct Control<'a> {
    pub name: &'a str,
    pub version: &'a str,
    pub arch: &'a str,
    pub section: &'a str,
    /// As `dpkg-gencontrol` counts it: each file's size rounded up to KiB, plus one per folder.
    pub installed_kib: u64,
    pub depends: &'a [String],
    pub recommends: &'a [&'a str],
    pub summary: &'a str,
    /// Lines of the long description; an empty line separates paragraphs.
    pub description: &'a str,
}

impl Control<'_> {
    pub fn render(&self) -> String {
        let mut c = String::new();
        let _ = writeln!(c, "Package: {}", self.name);
        let _ = writeln!(c, "Version: {}", self.version);
        let _ = writeln!(c, "Architecture: {}", self.arch);
        let _ = writeln!(c, "Maintainer: {MAINTAINER}");
        let _ = writeln!(c, "Installed-Size: {}", self.installed_kib);
        if !self.depends.is_empty() {
            let _ = writeln!(c, "Depends: {}", self.depends.join(", "));
        }
        if !self.recommends.is_empty() {
            let _ = writeln!(c, "Recommends: {}", self.recommends.join(", "));
        }
        let _ = writeln!(c, "Section: {}", self.section);
        let _ = writeln!(c, "Priority: optional");
        let _ = writeln!(c, "Description: {}", self.summary);
        for line in self.description.lines() {
            let line = line.trim();
            if line.is_empty() {
                c.push_str(" .\n");
            } else {
                let _ = writeln!(c, " {line}");
            }
        }
        c
    }
}

/// `sha256sum` output for these files (names as given, sorted).
pub fn sha256sums(files: &[(String, Vec<u8>)]) -> String {
    let mut sorted: Vec<&(String, Vec<u8>)> = files.iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(&b.0));
    sorted
        .iter()
        .map(|(name, bytes)| format!("{}  {name}\n", hex::encode(Sha256::digest(bytes))))
        .collect()
}

/// The `libc6`/`libgcc-s1` dependencies of an ELF binary, from `dpkg-shlibdeps` run in a
/// debhelper-like tree (`stage/debian/control`, `stage/debian/PKG/usr/bin/...`).
fn shlibs(stage: &Path, binary: &Path) -> Result<Vec<String>> {
    let out = Command::new("dpkg-shlibdeps")
        .current_dir(stage)
        .arg("-O")
        .arg(binary.strip_prefix(stage).unwrap_or(binary))
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => bail!(
            "dpkg-shlibdeps {} failed: {}",
            binary.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => {
            eprintln!(
                "warning: dpkg-shlibdeps not found ({e}; Debian: `apt-get install dpkg-dev`); \
                 assuming what the bookworm build needs: libc6 (>= 2.34), libgcc-s1 (>= 4.2)"
            );
            return Ok(vec!["libc6 (>= 2.34)".into(), "libgcc-s1 (>= 4.2)".into()]);
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let deps = text
        .lines()
        .find_map(|l| l.strip_prefix("shlibs:Depends="))
        .context("dpkg-shlibdeps printed no shlibs:Depends")?;
    Ok(deps.split(',').map(|d| d.trim().to_owned()).collect())
}

/// Writes `bytes` to `path` with `mode`, making its folders (0755) first.
fn put(path: &Path, bytes: &[u8], mode: u32) -> Result<()> {
    mkdirs(path.parent().context("a file without a folder")?)?;
    fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))?;
    fs::set_permissions(path, fs::Permissions::from_mode(mode))
        .with_context(|| format!("chmod {}", path.display()))
}

/// `mkdir -p` with mode 0755 on every folder it makes, whatever the umask.
fn mkdirs(dir: &Path) -> Result<()> {
    if dir.is_dir() {
        return Ok(());
    }
    if let Some(parent) = dir.parent() {
        mkdirs(parent)?;
    }
    fs::create_dir(dir).with_context(|| format!("mkdir {}", dir.display()))?;
    fs::set_permissions(dir, fs::Permissions::from_mode(0o755))
        .with_context(|| format!("chmod {}", dir.display()))
}

/// Copies a binary without its debug sections (`objcopy --strip-debug`; the symbol table
/// stays, so a backtrace still names functions), or as it is when objcopy is missing.
fn copy_binary(from: &Path, to: &Path) -> Result<()> {
    ensure!(
        from.is_file(),
        "{} does not exist (build it, or drop --no-build)",
        from.display()
    );
    mkdirs(to.parent().context("a file without a folder")?)?;
    let stripped = Command::new("objcopy")
        .arg("--strip-debug")
        .arg(from)
        .arg(to)
        .status()
        .is_ok_and(|s| s.success());
    if !stripped {
        eprintln!(
            "warning: objcopy --strip-debug failed; packaging {} unstripped",
            from.display()
        );
        fs::copy(from, to).with_context(|| format!("copying {}", from.display()))?;
    }
    fs::set_permissions(to, fs::Permissions::from_mode(0o755))?;
    Ok(())
}

/// Sizes as `dpkg-gencontrol` adds them up: KiB per file rounded up, 1 per folder or link.
fn installed_size_kib(root: &Path) -> Result<u64> {
    let mut total = 0;
    for entry in fs::read_dir(root)? {
        let entry = entry?;
        if entry.file_name() == "DEBIAN" {
            continue;
        }
        let meta = entry.metadata()?;
        total += if meta.is_dir() {
            1 + installed_size_kib(&entry.path())?
        } else if meta.is_file() {
            meta.len().div_ceil(1024)
        } else {
            1
        };
    }
    Ok(total)
}

fn run(cmd: &mut Command) -> Result<()> {
    let status = cmd
        .status()
        .with_context(|| format!("running {:?}", cmd.get_program()))?;
    ensure!(status.success(), "{cmd:?} failed ({status})");
    Ok(())
}

fn git(root: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .current_dir(root)
        .args(args)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn gzip(bytes: &[u8], dir: &Path, name: &str) -> Result<Vec<u8>> {
    let path = dir.join(name);
    put(&path, bytes, 0o644)?;
    // -n: no name or time stamp in the header, so the same input gives the same bytes.
    run(Command::new("gzip").args(["-9nf"]).arg(&path))?;
    let gz = path.with_file_name(format!("{name}.gz"));
    fs::read(&gz).with_context(|| format!("reading {}", gz.display()))
}

/// What every package's build needs: where things go, the version and the time stamps.
struct Ctx<'a> {
    root: &'a Path,
    dist: PathBuf,
    stage: PathBuf,
    version: &'static str,
    deb_version: String,
    arch: &'static str,
    rust_arch: &'static str,
    epoch: String,
    readme: Vec<u8>,
}

pub fn dist(args: &[String], root: &Path, target: &Path) -> Result<()> {
    let mut build = true;
    for a in args {
        match a.as_str() {
            "--no-build" => build = false,
            other => bail!("dist: unknown flag `{other}` (only --no-build)"),
        }
    }
    let version = env!("CARGO_PKG_VERSION");
    let rust_arch = std::env::consts::ARCH;
    let arch = deb_arch(rust_arch)
        .with_context(|| format!("no Debian architecture known for {rust_arch}"))?;
    ensure!(
        std::env::consts::OS == "linux",
        "dist builds Linux packages, on Linux"
    );
    if build {
        build_release(root)?;
    }
    let ctx = Ctx {
        root,
        dist: target.join("dist"),
        stage: target.join("dist-stage"),
        version,
        deb_version: format!("{version}-{REVISION}"),
        arch,
        rust_arch,
        epoch: source_epoch(root),
        readme: fs::read(root.join("README.md")).context("reading README.md")?,
    };
    for d in [&ctx.dist, &ctx.stage] {
        if d.exists() {
            fs::remove_dir_all(d).with_context(|| format!("removing {}", d.display()))?;
        }
        mkdirs(d)?;
    }
    let readme_gz = gzip(&ctx.readme, &ctx.stage, "README.md")?;
    // dpkg-shlibdeps wants a debian/control naming the packages.
    put(
        &ctx.stage.join("debian/control"),
        b"Source: glperf\n\nPackage: glperf-agent\nArchitecture: any\n\n\
          Package: glperf-server\nArchitecture: any\n",
        0o644,
    )?;
    let mut artifacts = Vec::new();
    for pkg in packages(&target.join("release"), &readme_gz) {
        println!("==> {}_{}_{}.deb", pkg.name, ctx.deb_version, ctx.arch);
        let (deb_name, bin_from, bin_path) = build_deb(&ctx, &pkg)?;
        artifacts.push(deb_name);
        artifacts.push(build_tarball(&ctx, &pkg, &bin_from, &bin_path)?);
    }
    write_sums(&ctx.dist, &artifacts)
}

/// The release build of both binaries, and a warning when the tree has uncommitted changes.
fn build_release(root: &Path) -> Result<()> {
    println!("==> building glperf-agent and glperf-server (release)");
    run(Command::new(env!("CARGO")).current_dir(root).args([
        "build",
        "--release",
        "--locked",
        "--bin",
        "glperf-agent",
        "--bin",
        "glperf-server",
    ]))?;
    if git(root, &["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty())
    {
        eprintln!(
            "warning: the work tree has uncommitted changes: the binaries' --version names \
             the last commit, not quite what they were built from"
        );
    }
    Ok(())
}

/// Reproducible time stamps: dpkg-deb and tar take the last commit's time, unless
/// `SOURCE_DATE_EPOCH` is set.
fn source_epoch(root: &Path) -> String {
    std::env::var("SOURCE_DATE_EPOCH")
        .ok()
        .or_else(|| git(root, &["log", "-1", "--format=%ct"]))
        .filter(|e| !e.is_empty() && e.bytes().all(|b| b.is_ascii_digit()))
        .unwrap_or_else(|| "0".into())
}

/// Stages `pkg`'s tree with its control files and builds its .deb; returns the .deb's name and
/// where its binary came from and went.
fn build_deb(ctx: &Ctx<'_>, pkg: &Package) -> Result<(String, PathBuf, PathBuf)> {
    let (stage, dist, deb_version, arch, epoch) = (
        &ctx.stage,
        &ctx.dist,
        &ctx.deb_version,
        ctx.arch,
        &ctx.epoch,
    );
    let tree = stage.join("debian").join(pkg.name);
    let mut binary = None;
    for f in &pkg.files {
        let path = tree.join(&f.path);
        match &f.content {
            Content::Bytes(b) => put(&path, b, f.mode)?,
            Content::Binary(from) => {
                copy_binary(from, &path)?;
                binary = Some((from.clone(), path.clone()));
            }
        }
    }
    let (bin_from, bin_path) = binary.context("a package without its binary")?;
    let mut depends = shlibs(stage, &bin_path)?;
    depends.extend(pkg.depends.iter().map(|d| (*d).to_owned()));
    let control = Control {
        name: pkg.name,
        version: deb_version,
        arch,
        section: pkg.section,
        installed_kib: installed_size_kib(&tree)?,
        depends: &depends,
        recommends: pkg.recommends,
        summary: pkg.summary,
        description: pkg.description,
    }
    .render();
    put(&tree.join("DEBIAN/control"), control.as_bytes(), 0o644)?;
    if !pkg.conffiles.is_empty() {
        let list: String = pkg.conffiles.iter().map(|c| format!("{c}\n")).collect();
        put(&tree.join("DEBIAN/conffiles"), list.as_bytes(), 0o644)?;
    }
    for (name, script) in pkg.scripts {
        put(&tree.join("DEBIAN").join(name), script.as_bytes(), 0o755)?;
    }
    let deb_name = format!("{}_{deb_version}_{arch}.deb", pkg.name);
    run(Command::new("dpkg-deb")
        .env("SOURCE_DATE_EPOCH", epoch)
        .args(["--build", "--root-owner-group", "-Zxz"])
        .arg(&tree)
        .arg(dist.join(&deb_name)))?;
    Ok((deb_name, bin_from, bin_path))
}

/// The tarball of `pkg`: the same binary, the README, the licences (and the server's unit and
/// settings file, for a hand-made install elsewhere); returns its name.
fn build_tarball(ctx: &Ctx<'_>, pkg: &Package, bin_from: &Path, bin_path: &Path) -> Result<String> {
    let (stage, dist, version, rust_arch, epoch, readme, root) = (
        &ctx.stage,
        &ctx.dist,
        ctx.version,
        ctx.rust_arch,
        &ctx.epoch,
        &ctx.readme,
        ctx.root,
    );
    let tar_dir = format!("{}-{version}-{rust_arch}-linux", pkg.name);
    let top = stage.join("tar").join(&tar_dir);
    let bin_name = bin_from.file_name().context("binary name")?;
    mkdirs(&top)?;
    fs::copy(bin_path, top.join(bin_name)).context("copying the binary")?;
    put(&top.join("README.md"), readme, 0o644)?;
    for licence in ["LICENSE-MIT", "LICENSE-APACHE"] {
        let text = fs::read(root.join(licence)).with_context(|| format!("reading {licence}"))?;
        put(&top.join(licence), &text, 0o644)?;
    }
    if pkg.name == "glperf-server" {
        put(&top.join("glperf-server.service"), UNIT.as_bytes(), 0o644)?;
        put(&top.join("server.env"), SERVER_ENV.as_bytes(), 0o644)?;
    }
    let tar_name = format!("{tar_dir}.tar");
    run(Command::new("tar")
        .args([
            "--sort=name",
            "--owner=0",
            "--group=0",
            "--numeric-owner",
            "--format=gnu",
        ])
        .arg(format!("--mtime=@{epoch}"))
        .arg("-cf")
        .arg(dist.join(&tar_name))
        .arg("-C")
        .arg(stage.join("tar"))
        .arg(&tar_dir))?;
    run(Command::new("gzip").arg("-9n").arg(dist.join(&tar_name)))?;
    Ok(format!("{tar_name}.gz"))
}

/// `SHA256SUMS` of the artifacts in `dist`, and a listing of them.
fn write_sums(dist: &Path, artifacts: &[String]) -> Result<()> {
    let mut hashed = Vec::new();
    for name in artifacts {
        let bytes = fs::read(dist.join(name)).with_context(|| format!("reading {name}"))?;
        hashed.push((name.clone(), bytes));
    }
    fs::write(dist.join("SHA256SUMS"), sha256sums(&hashed))?;
    println!("==> {}:", dist.display());
    for (name, bytes) in &hashed {
        println!("    {:>10}  {name}", bytes.len());
    }
    println!("               SHA256SUMS");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn architectures_and_control() {
        assert_eq!(deb_arch("x86_64"), Some("amd64"));
        assert_eq!(deb_arch("aarch64"), Some("arm64"));
        assert_eq!(deb_arch("wasm32"), None);
        let c = Control {
            name: "glperf-agent",
            version: "0.1.0-1",
            arch: "amd64",
            section: "graphics",
            installed_kib: 12_345,
            depends: &["libc6 (>= 2.34)".into(), "libegl1".into()],
            recommends: &["hwdata"],
            summary: "short",
            description: "first line\n\nsecond paragraph",
        }
        .render();
        assert_eq!(
            c,
            "Package: glperf-agent\nVersion: 0.1.0-1\nArchitecture: amd64\n\
             Maintainer: glperf developers <glperf@users.noreply.invalid>\n\
             Installed-Size: 12345\nDepends: libc6 (>= 2.34), libegl1\nRecommends: hwdata\n\
             Section: graphics\n\
             Priority: optional\nDescription: short\n first line\n .\n second paragraph\n"
        );
    }

    #[test]
    fn packages_hold_what_the_layout_promises() {
        let pk = packages(Path::new("/r"), b"gz");
        let paths =
            |i: usize| -> Vec<&str> { pk[i].files.iter().map(|f| f.path.as_str()).collect() };
        assert_eq!(pk[0].name, "glperf-agent");
        assert!(paths(0).contains(&"usr/bin/glperf-agent"));
        assert_eq!(pk[1].name, "glperf-server");
        for p in ["usr/bin/glperf-server", UNIT_PATH, SERVER_ENV_PATH] {
            assert!(paths(1).contains(&p), "{p}");
        }
        // Every conffile is a file of the package.
        for c in pk.iter().flat_map(|p| p.conffiles) {
            assert!(paths(1).contains(&&c[1..]), "{c}");
        }
        // Descriptions fit an 80-column terminal; summaries are one line.
        for p in &pk {
            assert!(
                p.summary.len() <= 80 && !p.summary.contains('\n'),
                "{}",
                p.name
            );
            assert!(p.description.lines().all(|l| l.trim().len() < 80));
        }
    }

    #[test]
    fn unit_names_the_layout_and_the_hardening() {
        for line in [
            "User=glperf",
            "Group=glperf",
            "EnvironmentFile=/etc/glperf/server.env",
            "ExecStart=/usr/bin/glperf-server",
            "StateDirectory=glperf",
            "WorkingDirectory=/var/lib/glperf",
            "ReadWritePaths=/var/lib/glperf",
            "Restart=on-failure",
            "NoNewPrivileges=yes",
            "ProtectSystem=strict",
            "ProtectHome=yes",
            "PrivateTmp=yes",
            "CapabilityBoundingSet=",
            "RestrictAddressFamilies=AF_INET AF_INET6 AF_UNIX",
        ] {
            assert!(UNIT.lines().any(|l| l == line), "{line} not in the unit");
        }
        // The scripts are POSIX sh that stop at the first error and never fail the install
        // over systemd.
        for s in [POSTINST, PRERM, POSTRM] {
            assert!(s.starts_with("#!/bin/sh\n") && s.contains("\nset -e\n"));
            assert!(s.trim_end().ends_with("exit 0"));
        }
        // Nothing is enabled or started on a first install, and systemd is asked only when
        // it runs.
        let code = |s: &'static str| s.lines().filter(|l| !l.trim_start().starts_with('#'));
        assert!(code(POSTINST).all(|l| !l.contains("enable") && !l.contains(" start")));
        assert!(POSTINST.contains("if [ -d /run/systemd/system ]; then"));
        assert!(SERVER_ENV.contains("\nDATABASE_URL=sqlite:///var/lib/glperf/glperf.db\n"));
    }

    #[test]
    fn sums_look_like_sha256sum() {
        let s = sha256sums(&[
            ("b.deb".into(), b"abc".to_vec()),
            ("a.tar.gz".into(), vec![]),
        ]);
        assert_eq!(
            s,
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855  a.tar.gz\n\
             ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad  b.deb\n"
        );
    }
}
