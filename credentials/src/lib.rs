//! Who may join a swarm that spans hosts: one certificate authority made for the swarm, and
//! for each host of its layout a certificate and key signed by it. Gateways accept a
//! connection only from a peer that shows one of these certificates (mutual TLS), and the
//! name in a certificate is the host it speaks for.
//!
//! A directory of credentials holds `ca.pem` and, for every host, `<host>.pem` and
//! `<host>.key`. Each host needs `ca.pem` and its own pair; the authority's own key is thrown
//! away once the hosts' certificates are signed, so no one can sign another host later.

use std::path::{Path, PathBuf};

#[cfg(feature = "make")]
mod make;
#[cfg(feature = "make")]
pub use make::{HostPair, SwarmCredentials};

/// The file of the swarm's certificate authority in a credentials directory.
pub const AUTHORITY_FILE: &str = "ca.pem";

/// Why credentials could not be made, written or found.
#[derive(Debug, thiserror::Error)]
pub enum CredentialsError {
    /// The certificate library refused to make a key or a certificate.
    #[cfg(feature = "make")]
    #[error("cannot make the swarm's {what}: {cause}")]
    Make {
        /// What was being made.
        what: String,
        /// Why not.
        #[source]
        cause: rcgen::Error,
    },
    /// A file of the directory is there already: credentials are never overwritten, since
    /// hosts that run with the old ones would be shut out.
    #[error(
        "{0} is there already: credentials are never overwritten (remove the directory to make new ones for every host)"
    )]
    AlreadyThere(PathBuf),
    /// A file could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why not.
        #[source]
        cause: std::io::Error,
    },
    /// A file a host needs is missing or unreadable.
    #[error(
        "cannot read {path}: a host needs {AUTHORITY_FILE} and its own .pem and .key (make them once with `swarm credentials --hosts FILE`, copy the directory to every host)"
    )]
    Read {
        /// The file.
        path: PathBuf,
        /// Why not.
        #[source]
        cause: std::io::Error,
    },
    /// A file is not what its name says.
    #[error("{path} does not hold {what}")]
    NotPem {
        /// The file.
        path: PathBuf,
        /// What it should hold.
        what: &'static str,
    },
}

/// The credentials of one host, as it needs them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostCredentials {
    /// The swarm's certificate authority.
    pub authority: PathBuf,
    /// The host's certificate.
    pub certificate: PathBuf,
    /// The host's private key.
    pub key: PathBuf,
}

impl HostCredentials {
    /// Host `host`'s files in `dir`, each checked to be there and to hold what it should.
    pub fn in_dir(dir: &Path, host: &str) -> Result<Self, CredentialsError> {
        let found = Self {
            authority: dir.join(AUTHORITY_FILE),
            certificate: dir.join(format!("{host}.pem")),
            key: dir.join(format!("{host}.key")),
        };
        expect_pem(&found.authority, "CERTIFICATE", "a certificate")?;
        expect_pem(&found.certificate, "CERTIFICATE", "a certificate")?;
        expect_pem(&found.key, "PRIVATE KEY", "a private key")?;
        Ok(found)
    }
}

fn expect_pem(path: &Path, label: &str, what: &'static str) -> Result<(), CredentialsError> {
    let text = std::fs::read_to_string(path).map_err(|cause| CredentialsError::Read {
        path: path.to_path_buf(),
        cause,
    })?;
    if !text
        .trim_start()
        .starts_with(&format!("-----BEGIN {label}-----"))
    {
        return Err(CredentialsError::NotPem {
            path: path.to_path_buf(),
            what,
        });
    }
    Ok(())
}

/// Where the credentials of the layout in `hosts_file` are looked for unless told:
/// `hosts.toml` → `hosts.credentials` beside it.
pub fn default_dir(hosts_file: &Path) -> PathBuf {
    hosts_file.with_extension("credentials")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cred-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    const CERT: &str = "-----BEGIN CERTIFICATE-----\n";

    #[test]
    fn a_host_finds_its_files_or_is_told_which_is_missing() {
        let dir = scratch("find");
        for f in ["ca.pem", "a.pem"] {
            std::fs::write(dir.join(f), CERT).unwrap();
        }
        std::fs::write(dir.join("a.key"), "-----BEGIN PRIVATE KEY-----\n").unwrap();
        let a = HostCredentials::in_dir(&dir, "a").unwrap();
        assert_eq!(a.key, dir.join("a.key"));
        let e = HostCredentials::in_dir(&dir, "c").unwrap_err();
        assert!(
            matches!(&e, CredentialsError::Read { path, .. } if path.ends_with("c.pem")),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_file_that_is_not_pem_is_named() {
        let dir = scratch("bad");
        for f in ["ca.pem", "a.pem"] {
            std::fs::write(dir.join(f), CERT).unwrap();
        }
        std::fs::write(dir.join("a.key"), "garbage").unwrap();
        let e = HostCredentials::in_dir(&dir, "a").unwrap_err();
        assert!(
            matches!(&e, CredentialsError::NotPem { path, .. } if path.ends_with("a.key")),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_default_directory_sits_beside_the_layout() {
        assert_eq!(
            default_dir(Path::new("/x/hosts.toml")),
            PathBuf::from("/x/hosts.credentials")
        );
    }
}
