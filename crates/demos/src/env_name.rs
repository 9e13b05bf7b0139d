//! The one parser of environment names: `Hopper`, `hopper`, `Hopper-v4`, `Hopper-v2`, ... all
//! name Hopper. The trainer, the envs crate and `xtask fetch-demos` all go through it.

/// The four ValueDICE envs: (name, obs dim, act dim). Ant uses the 111-dim v2 layout.
pub const KNOWN_ENVS: [(&str, usize, usize); 4] = [
    ("Ant", 111, 8),
    ("HalfCheetah", 17, 6),
    ("Hopper", 11, 3),
    ("Walker2d", 17, 6),
];

/// The names of [`KNOWN_ENVS`], in its order.
pub const ENV_NAMES: [&str; 4] = {
    let mut names = [""; 4];
    let mut i = 0;
    while i < names.len() {
        names[i] = KNOWN_ENVS[i].0;
        i += 1;
    }
    names
};

/// A name that is none of [`KNOWN_ENVS`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown env `{name}` (known: {}; any case, optionally with a -vN suffix)",
    ENV_NAMES.join(", ")
)]
pub struct UnknownEnv {
    pub name: String,
}

/// `name` without a `-vN` version suffix (N digits): `Hopper-v4` → `Hopper`; `my-vision-env`
/// stays as it is.
fn strip_version(name: &str) -> &str {
    match name.rsplit_once("-v") {
        Some((base, v)) if !v.is_empty() && v.bytes().all(|c| c.is_ascii_digit()) => base,
        _ => name,
    }
}

/// The known env `name` stands for, ignoring case and a `-vN` suffix.
pub fn canonical_name(name: &str) -> Result<&'static str, UnknownEnv> {
    known(name).map(|(n, _, _)| n)
}

/// The [`KNOWN_ENVS`] entry of `name`.
pub(crate) fn known(name: &str) -> Result<(&'static str, usize, usize), UnknownEnv> {
    let base = strip_version(name);
    KNOWN_ENVS
        .into_iter()
        .find(|(n, _, _)| n.eq_ignore_ascii_case(base))
        .ok_or_else(|| UnknownEnv {
            name: name.to_string(),
        })
}

/// The canonical name of a known env, or for any other (a library user's own env) the name
/// without its `-vN` suffix.
pub fn base_name(name: &str) -> &str {
    canonical_name(name).unwrap_or_else(|_| strip_version(name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_names_in_any_case_and_version() {
        for name in [
            "Hopper",
            "hopper",
            "HOPPER",
            "Hopper-v4",
            "Hopper-v2",
            "hopper-v10",
        ] {
            assert_eq!(canonical_name(name), Ok("Hopper"), "{name}");
        }
        assert_eq!(canonical_name("halfcheetah-v4"), Ok("HalfCheetah"));
        assert_eq!(canonical_name("walker2d"), Ok("Walker2d"));
        assert_eq!(canonical_name("Ant-v2"), Ok("Ant"));
    }

    #[test]
    fn unknown_names_list_the_known_ones() {
        for name in [
            "Humanoid",
            "Hopper-v",
            "Hopper-vx",
            "Hopperv4",
            "Hopper-foo",
            "",
            "-v4",
        ] {
            let e = canonical_name(name).unwrap_err();
            assert_eq!(e.name, name);
            let msg = e.to_string();
            assert!(msg.contains(&format!("unknown env `{name}`")), "{msg}");
            assert!(msg.contains("Ant, HalfCheetah, Hopper, Walker2d"), "{msg}");
        }
    }

    #[test]
    fn spec_of_a_known_name() {
        let spec = crate::EnvSpec::known("walker2d-v4").unwrap();
        assert_eq!(spec, crate::EnvSpec::new("Walker2d", 17, 6, 1000));
        assert_eq!(crate::EnvSpec::known("Ant").unwrap().obs_dim, 111);
        assert!(crate::EnvSpec::known("Humanoid-v2").is_err());
    }

    #[test]
    fn user_names_lose_only_a_version_suffix() {
        assert_eq!(base_name("hopper-v4"), "Hopper");
        assert_eq!(base_name("MyEnv-v1"), "MyEnv");
        assert_eq!(base_name("my-vision-env"), "my-vision-env");
        assert_eq!(strip_version("a-v1-v2"), "a-v1");
    }
}
