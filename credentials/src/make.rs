//! Making a swarm's credentials: an authority, and a certificate per host signed by it.

use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
    KeyUsagePurpose, SanType,
};
use swarm_config::{HostEntry, HostLayout};

use crate::{AUTHORITY_FILE, CredentialsError};

/// One host's certificate and key, in PEM.
#[derive(Debug, Clone)]
pub struct HostPair {
    /// The host's name, also its certificate's common name.
    pub host: String,
    /// Its certificate, signed by the swarm's authority.
    pub certificate: String,
    /// Its private key.
    pub key: String,
}

/// A swarm's credentials, made and not yet written.
#[derive(Debug, Clone)]
pub struct SwarmCredentials {
    /// The authority's certificate, in PEM.
    pub authority: String,
    /// Every host's pair, in the layout's order.
    pub hosts: Vec<HostPair>,
}

fn made<T>(what: &str, r: Result<T, rcgen::Error>) -> Result<T, CredentialsError> {
    r.map_err(|cause| CredentialsError::Make {
        what: what.to_string(),
        cause,
    })
}

impl SwarmCredentials {
    /// Makes a new authority named `name` and a pair for every host of `layout`.
    pub fn make(name: &str, layout: &HostLayout) -> Result<Self, CredentialsError> {
        let authority_key = made("authority's key", KeyPair::generate())?;
        let mut params = made("authority", CertificateParams::new(Vec::<String>::new()))?;
        params
            .distinguished_name
            .push(DnType::CommonName, format!("CIRBA swarm {name}"));
        params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let authority = made("authority", params.self_signed(&authority_key))?;
        let hosts = layout
            .host
            .iter()
            .map(|h| host_pair(h, &authority, &authority_key))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            authority: authority.pem(),
            hosts,
        })
    }

    /// Writes them into `dir` (made if missing): `ca.pem`, and `<host>.pem` and `<host>.key`
    /// (readable by the owner alone) for every host. Refuses before writing anything if any
    /// of those files is there already. Returns the files written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, CredentialsError> {
        let mut files = vec![(dir.join(AUTHORITY_FILE), &self.authority, 0o644)];
        for pair in &self.hosts {
            files.push((
                dir.join(format!("{}.pem", pair.host)),
                &pair.certificate,
                0o644,
            ));
            files.push((dir.join(format!("{}.key", pair.host)), &pair.key, 0o600));
        }
        if let Some((there, ..)) = files.iter().find(|(path, ..)| path.exists()) {
            return Err(CredentialsError::AlreadyThere(there.clone()));
        }
        let write_err = |path: &Path| {
            let path = path.to_path_buf();
            move |cause| CredentialsError::Write { path, cause }
        };
        std::fs::create_dir_all(dir).map_err(write_err(dir))?;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .map_err(write_err(dir))?;
        for (path, text, mode) in &files {
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(*mode)
                .open(path)
                .and_then(|mut f| f.write_all(text.as_bytes()))
                .map_err(write_err(path))?;
        }
        Ok(files.into_iter().map(|(path, ..)| path).collect())
    }
}

fn host_pair(
    host: &HostEntry,
    authority: &rcgen::Certificate,
    authority_key: &KeyPair,
) -> Result<HostPair, CredentialsError> {
    let what = format!("certificate of host {}", host.name);
    let key = made(&what, KeyPair::generate())?;
    // the name for peers that check it, the address for those that dial it
    let mut params = made(&what, CertificateParams::new(vec![host.name.clone()]))?;
    params
        .subject_alt_names
        .push(SanType::IpAddress(host.address));
    params
        .distinguished_name
        .push(DnType::CommonName, host.name.clone());
    params.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    let certificate = made(&what, params.signed_by(&key, authority, authority_key))?;
    Ok(HostPair {
        host: host.name.clone(),
        certificate: certificate.pem(),
        key: key.serialize_pem(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::HostCredentials;

    const TWO: &str = "[[host]]\nname = \"a\"\naddress = \"10.77.0.1\"\nrobots = [1, 2]\nworld = true\n\n[[host]]\nname = \"b\"\naddress = \"10.77.0.2\"\nrobots = [3]\n";

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cred-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn every_host_gets_its_pair_and_finds_it() {
        let layout = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        let made = SwarmCredentials::make("test", &layout).unwrap();
        let dir = scratch("pair");
        let files = made.write(&dir).unwrap();
        assert_eq!(files.len(), 5);
        let b = HostCredentials::in_dir(&dir, "b").unwrap();
        assert_eq!(b.key, dir.join("b.key"));
        let mode = std::fs::metadata(&b.key).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600, "a key is its owner's alone");
        assert_ne!(made.hosts[0].key, made.hosts[1].key);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn credentials_are_never_overwritten() {
        let layout = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        let dir = scratch("again");
        SwarmCredentials::make("one", &layout)
            .unwrap()
            .write(&dir)
            .unwrap();
        let before = std::fs::read_to_string(dir.join("a.key")).unwrap();
        let e = SwarmCredentials::make("two", &layout)
            .unwrap()
            .write(&dir)
            .unwrap_err();
        assert!(matches!(e, CredentialsError::AlreadyThere(_)), "{e}");
        assert_eq!(std::fs::read_to_string(dir.join("a.key")).unwrap(), before);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
