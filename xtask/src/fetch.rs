//! `cargo xtask fetch-demos`: download (or copy from a mirror) the ValueDICE expert files,
//! validate each one, record its sha256 in `manifest.json`, and move it into place.
//!
//! Every file goes through the same steps:
//! 1. transfer into `<dest>/<file>.part` — over HTTP(S) with an HTTP Range request resuming
//!    whatever a previous, interrupted transfer left there (206 appends; a server that ignores
//!    Range answers 200 and the transfer restarts from byte 0), or by copying from a directory;
//! 2. validate the `.part` file with [`demos::read_npz`] against the env's dimensions
//!    (a file that fails is deleted: nothing invalid is ever left in place);
//! 3. record its sha256 in `<dest>/manifest.json`, fsync, and rename it to `<dest>/<file>`.
//!
//! A file already in place whose hash matches the manifest is skipped.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use demos::manifest::{self, Entry};
use demos::{DemoError, EnvSpec};
use indicatif::{ProgressBar, ProgressStyle};

/// The ValueDICE bucket.
pub const DEFAULT_BASE_URL: &str = "https://storage.googleapis.com/gresearch/value_dice/datasets/";
/// The four files' envs, in the order they are fetched.
pub const ENVS: [&str; 4] = demos::ENV_NAMES;
/// The mirror every machine of this project has.
pub const MIRROR_HINT: &str = "../shared/experts/datasets";

/// File name for an env: `Hopper` → `Hopper-v2.npz`.
pub fn file_name(env: &str) -> String {
    format!("{env}-v2.npz")
}

/// Where the files come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// An http(s) base URL; the file name is appended (a missing `/` is added).
    Url(String),
    /// A directory holding the files under the same names.
    Dir(PathBuf),
}

impl Source {
    /// `http://…` and `https://…` are URLs; anything else is a directory.
    pub fn parse(s: &str) -> Self {
        if s.starts_with("http://") || s.starts_with("https://") {
            Source::Url(s.to_string())
        } else {
            Source::Dir(PathBuf::from(s))
        }
    }

    fn location(&self, file: &str) -> String {
        match self {
            Source::Url(base) if base.ends_with('/') => format!("{base}{file}"),
            Source::Url(base) => format!("{base}/{file}"),
            Source::Dir(d) => d.join(file).display().to_string(),
        }
    }
}

#[derive(Clone, Debug)]
pub struct FetchOptions {
    /// Envs to fetch (any spelling [`demos::canonical_name`] takes).
    pub envs: Vec<String>,
    pub source: Source,
    pub dest: PathBuf,
    /// Fetch again even if a verified copy is in place.
    pub force: bool,
    /// Resumed attempts after a transfer is cut off, within one call.
    pub retries: u32,
    pub connect_timeout: Duration,
    /// Draw indicatif progress bars (on stderr).
    pub progress: bool,
}

impl FetchOptions {
    pub fn new(source: Source, dest: &Path) -> Self {
        Self {
            envs: ENVS.iter().map(|s| s.to_string()).collect(),
            source,
            dest: dest.to_path_buf(),
            force: false,
            retries: 3,
            connect_timeout: Duration::from_secs(5),
            progress: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FetchError {
    #[error(transparent)]
    UnknownEnv(#[from] demos::UnknownEnv),
    #[error(
        "cannot reach {url}: {reason}\n  offline? fetch from a mirror instead: cargo xtask fetch-demos --mirror {MIRROR_HINT}"
    )]
    Unreachable { url: String, reason: String },
    #[error("{url}: the server answered HTTP {status}")]
    Status { url: String, status: u16 },
    #[error(
        "{url}: transfer cut off after {got} of {} bytes ({reason}); run the command again to resume",
        total.map_or("?".to_string(), |t| t.to_string())
    )]
    Cut {
        url: String,
        got: u64,
        total: Option<u64>,
        reason: String,
    },
    #[error("{url}: {reason}")]
    Protocol { url: String, reason: String },
    #[error(
        "{file} from {source_loc} is not a valid {env} demonstration file, so it was removed: {error}"
    )]
    Invalid {
        file: String,
        source_loc: String,
        env: String,
        error: Box<DemoError>,
    },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Demo(Box<DemoError>),
}

impl From<DemoError> for FetchError {
    fn from(e: DemoError) -> Self {
        FetchError::Demo(Box::new(e))
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> FetchError + '_ {
    move |source| FetchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What happened to one file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Already in place and matching the manifest.
    Present(Entry),
    /// Transferred, validated, recorded and moved into place.
    Fetched(Entry),
}

/// Fetches every env of `opts` in turn; stops at the first error.
pub fn fetch(opts: &FetchOptions) -> Result<Vec<(String, Outcome)>, FetchError> {
    let specs: Vec<EnvSpec> = opts
        .envs
        .iter()
        .map(|e| EnvSpec::known(e).map_err(FetchError::from))
        .collect::<Result<_, _>>()?;
    std::fs::create_dir_all(&opts.dest).map_err(io(&opts.dest))?;
    let agent = agent(opts.connect_timeout);
    let mut done = Vec::new();
    for spec in &specs {
        let outcome = fetch_one(opts, &agent, spec)?;
        done.push((file_name(&spec.name), outcome));
    }
    Ok(done)
}

/// HTTP(S) client. TLS goes through native-tls (the system OpenSSL: builds in seconds where
/// rustls' default aws-lc backend compiles a C library for minutes) with the bundled webpki root
/// certificates. ureq defaults to rustls and panics on https if that is not compiled in, so the
/// provider is set explicitly.
fn agent(connect_timeout: Duration) -> ureq::Agent {
    let tls = ureq::tls::TlsConfig::builder()
        .provider(ureq::tls::TlsProvider::NativeTls)
        .build();
    ureq::Agent::config_builder()
        .tls_config(tls)
        .timeout_connect(Some(connect_timeout))
        .timeout_recv_response(Some(Duration::from_secs(30)))
        .http_status_as_error(false)
        .build()
        .into()
}

fn fetch_one(
    opts: &FetchOptions,
    agent: &ureq::Agent,
    spec: &EnvSpec,
) -> Result<Outcome, FetchError> {
    let file = file_name(&spec.name);
    let target = opts.dest.join(&file);
    if target.exists() && !opts.force {
        match manifest::verify(&target) {
            Ok(entry) => return Ok(Outcome::Present(entry)),
            Err(e) => eprintln!("{e}\n  fetching {file} again"),
        }
    }
    let part = opts.dest.join(format!("{file}.part"));
    let loc = opts.source.location(&file);
    let bar = progress_bar(opts.progress, &file);
    match &opts.source {
        Source::Url(_) => download(agent, &loc, &part, opts.retries, &bar)?,
        Source::Dir(_) => copy(Path::new(&loc), &part, &bar)?,
    }
    bar.finish_and_clear();

    let trajs = match demos::read_npz(&part, spec) {
        Ok(t) => t,
        Err(error) => {
            let _ = std::fs::remove_file(&part);
            return Err(FetchError::Invalid {
                file,
                source_loc: loc,
                env: spec.name.clone(),
                error: Box::new(error),
            });
        }
    };
    let entry = Entry {
        sha256: manifest::sha256_file(&part)?,
        bytes: std::fs::metadata(&part).map_err(io(&part))?.len(),
        env: spec.name.clone(),
        source: loc,
        trajectories: trajs.len(),
        examples: trajs.iter().map(|t| t.len()).sum(),
    };
    File::open(&part)
        .and_then(|f| f.sync_all())
        .map_err(io(&part))?;
    manifest::record(&opts.dest, &file, entry.clone())?;
    std::fs::rename(&part, &target).map_err(io(&target))?;
    Ok(Outcome::Fetched(entry))
}

fn progress_bar(show: bool, file: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::no_length();
    let style = ProgressStyle::with_template(
        "{msg:20} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
    )
    .map(|s| s.progress_chars("=> "))
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_message(file.to_string());
    bar
}

fn copy(src: &Path, part: &Path, bar: &ProgressBar) -> Result<(), FetchError> {
    let mut from = File::open(src).map_err(io(src))?;
    bar.set_length(from.metadata().map_err(io(src))?.len());
    let mut to = File::create(part).map_err(io(part))?;
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = from.read(&mut buf).map_err(io(src))?;
        if n == 0 {
            return Ok(());
        }
        to.write_all(&buf[..n]).map_err(io(part))?;
        bar.inc(n as u64);
    }
}

/// Downloads `url` into `part`, resuming what is there, retrying cut-off transfers.
fn download(
    agent: &ureq::Agent,
    url: &str,
    part: &Path,
    retries: u32,
    bar: &ProgressBar,
) -> Result<(), FetchError> {
    let mut attempt = 0;
    loop {
        match download_once(agent, url, part, bar) {
            Err(FetchError::Cut { .. }) if attempt < retries => {
                attempt += 1;
                bar.println(format!(
                    "{url}: transfer cut off, resuming (attempt {attempt} of {retries})"
                ));
            }
            other => return other,
        }
    }
}

fn download_once(
    agent: &ureq::Agent,
    url: &str,
    part: &Path,
    bar: &ProgressBar,
) -> Result<(), FetchError> {
    let have = std::fs::metadata(part).map(|m| m.len()).unwrap_or(0);
    let mut req = agent.get(url).header("Accept-Encoding", "identity");
    if have > 0 {
        req = req.header("Range", format!("bytes={have}-"));
    }
    let resp = req.call().map_err(|e| classify(url, e))?;
    let status = resp.status().as_u16();
    let header = |name: &str| {
        resp.headers()
            .get(name)
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
    };
    let length: Option<u64> = header("content-length").and_then(|v| v.trim().parse().ok());
    let (start, total) = match status {
        200 => (0, length),
        206 => {
            let range = header("content-range").unwrap_or_default();
            let (start, total) =
                parse_content_range(&range).ok_or_else(|| FetchError::Protocol {
                    url: url.to_string(),
                    reason: format!("206 with an unreadable Content-Range `{range}`"),
                })?;
            if start != have {
                return Err(FetchError::Protocol {
                    url: url.to_string(),
                    reason: format!("asked to resume at byte {have}, the server sent from {start}"),
                });
            }
            (start, total)
        }
        416 if have > 0 => {
            // the partial file is not a prefix of this one (or already complete): start over
            std::fs::remove_file(part).map_err(io(part))?;
            return download_once(agent, url, part, bar);
        }
        s => {
            return Err(FetchError::Status {
                url: url.to_string(),
                status: s,
            });
        }
    };
    let mut out = OpenOptions::new()
        .create(true)
        .write(true)
        .append(start > 0)
        .truncate(start == 0)
        .open(part)
        .map_err(io(part))?;
    bar.set_length(total.unwrap_or(0));
    bar.set_position(start);
    let mut body = resp.into_body().into_reader();
    let mut buf = vec![0u8; 1 << 16];
    let mut got = start;
    let cut = |got: u64, reason: String| FetchError::Cut {
        url: url.to_string(),
        got,
        total,
        reason,
    };
    loop {
        let n = match body.read(&mut buf) {
            Ok(n) => n,
            Err(e) => {
                out.flush().map_err(io(part))?;
                return Err(cut(got, e.to_string()));
            }
        };
        if n == 0 {
            break;
        }
        out.write_all(&buf[..n]).map_err(io(part))?;
        got += n as u64;
        bar.set_position(got);
    }
    out.flush().map_err(io(part))?;
    match total {
        Some(t) if got < t => Err(cut(got, "the connection closed early".into())),
        Some(t) if got > t => Err(FetchError::Protocol {
            url: url.to_string(),
            reason: format!("received {got} bytes, more than the announced {t}"),
        }),
        _ => Ok(()),
    }
}

/// `bytes START-END/TOTAL` → (START, TOTAL if known).
fn parse_content_range(v: &str) -> Option<(u64, Option<u64>)> {
    let rest = v.trim().strip_prefix("bytes ")?;
    let (range, total) = rest.split_once('/')?;
    let (start, _end) = range.split_once('-')?;
    let start = start.trim().parse().ok()?;
    let total = match total.trim() {
        "*" => None,
        t => Some(t.parse().ok()?),
    };
    Some((start, total))
}

/// Connection-level failures become `Unreachable` (with the mirror hint); others stay protocol errors.
fn classify(url: &str, e: ureq::Error) -> FetchError {
    let reason = e.to_string();
    match e {
        ureq::Error::HostNotFound
        | ureq::Error::ConnectionFailed
        | ureq::Error::Timeout(_)
        | ureq::Error::Io(_)
        | ureq::Error::Tls(_) => FetchError::Unreachable {
            url: url.to_string(),
            reason,
        },
        _ => FetchError::Protocol {
            url: url.to_string(),
            reason,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::parse_content_range;

    #[test]
    fn content_range() {
        assert_eq!(
            parse_content_range("bytes 100-199/200"),
            Some((100, Some(200)))
        );
        assert_eq!(parse_content_range("bytes 5-9/*"), Some((5, None)));
        assert_eq!(parse_content_range("items 1-2/3"), None);
        assert_eq!(parse_content_range("bytes x-9/10"), None);
    }
}
