//! Accounts: bearer API tokens and who may see what.
//!
//! A token is 32 random bytes from the OS (`getrandom`), shown once as
//! `rct_` + base64url; the store keeps only its SHA-256 (hex). A request's token
//! is hashed and the hash looked up (in memory, then in SQLite), so no
//! comparison ever involves the secret itself: a timing difference in the
//! lookup could at most tell an attacker a prefix of a SHA-256 value, which
//! does not help to find a preimage. Hence no constant-time comparison is
//! needed (and none is done).
//!
//! With auth off every request acts as the admin user `local` (what a
//! single-user server on loopback did before accounts existed).
use crate::store::{Store, TokenOwner};
use base64::Engine as _;
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, RwLock};

/// The user of jobs submitted without auth, and of jobs from before accounts.
pub const LOCAL_USER: &str = "local";

/// Who is calling.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Caller {
    pub user: String,
    pub admin: bool,
}

impl Caller {
    pub fn local() -> Caller {
        Caller {
            user: LOCAL_USER.into(),
            admin: true,
        }
    }

    /// May this caller see and cancel a job of `owner` (`None`: a pre-accounts job)?
    pub fn may_access(&self, owner: Option<&str>) -> bool {
        self.admin || owner.unwrap_or(LOCAL_USER) == self.user
    }
}

/// `serve --auth`: on, off, or decided by the bind address.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AuthMode {
    On,
    Off,
}

/// Auth is on when asked for, or by default whenever the server listens
/// beyond loopback.
pub fn auth_enabled(mode: Option<AuthMode>, bind: &SocketAddr) -> bool {
    match mode {
        Some(AuthMode::On) => true,
        Some(AuthMode::Off) => false,
        None => !bind.ip().is_loopback(),
    }
}

/// Hex SHA-256 of a token.
pub fn token_hash(token: &str) -> String {
    let d = Sha256::digest(token.as_bytes());
    let mut s = String::with_capacity(64);
    for b in d {
        s.push_str(&format!("{b:02x}"));
    }
    s
}

/// A fresh token: `rct_` + 32 random bytes in base64url.
pub fn new_token() -> Result<String, String> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes).map_err(|e| format!("no randomness from the OS: {e}"))?;
    Ok(format!(
        "rct_{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)
    ))
}

/// A user name: 1 to 64 of `[A-Za-z0-9._-]`.
pub fn check_user_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "--user {name:?}: use 1 to 64 letters, digits, '.', '_' or '-'"
        ))
    }
}

/// `rockcut-server token create`: store the hash, return the token.
pub fn create_token(store: &Store, user: &str, admin: bool) -> Result<String, String> {
    check_user_name(user)?;
    let token = new_token()?;
    store
        .add_token(user, admin, &token_hash(&token), crate::jobs::now_s())
        .map_err(|e| format!("store: {e}"))?;
    Ok(token)
}

/// `rockcut-server token ...`
#[derive(clap::Subcommand, Debug)]
pub enum TokenCommand {
    /// Create a token for a user; prints it once, as the last line (only its hash is kept).
    Create {
        /// The user the token acts for (created if new).
        #[arg(long)]
        user: String,
        /// The token sees and cancels every user's jobs.
        #[arg(long)]
        admin: bool,
        /// Data directory of the server.
        #[arg(long, env = "ROCKCUT_DATA", default_value = "./rockcut-data")]
        data: std::path::PathBuf,
    },
}

pub fn token_command(cmd: TokenCommand) -> Result<(), String> {
    match cmd {
        TokenCommand::Create { user, admin, data } => {
            std::fs::create_dir_all(&data).map_err(|e| format!("{}: {e}", data.display()))?;
            let store = Store::open(&data.join("rockcut.sqlite"))
                .map_err(|e| format!("store {}: {e}", data.display()))?;
            let token = create_token(&store, &user, admin)?;
            eprintln!(
                "token for {user}{} (shown once; only its SHA-256 is stored in {}):",
                if admin { " (admin)" } else { "" },
                data.join("rockcut.sqlite").display()
            );
            println!("{token}");
            Ok(())
        }
    }
}

/// Why a request is refused.
#[derive(Debug, PartialEq, Eq)]
pub enum AuthError {
    /// No `Authorization: Bearer` header, or an unknown token (401).
    Missing,
    Unknown,
    /// The store could not be asked.
    Store(String),
}

/// The request authenticator: on or off, with a cache of known token hashes.
pub struct Auth {
    pub enabled: bool,
    store: Arc<Store>,
    known: RwLock<HashMap<String, TokenOwner>>,
}

impl Auth {
    pub fn new(enabled: bool, store: Arc<Store>) -> Auth {
        Auth {
            enabled,
            store,
            known: RwLock::new(HashMap::new()),
        }
    }

    /// The caller of a request with this `Authorization` header value, when
    /// that needs no store access: auth off, no token (an error), or a token
    /// seen before. `Ok(None)`: ask [`Auth::caller`].
    pub fn cached(&self, authorization: Option<&str>) -> Result<Option<Caller>, AuthError> {
        if !self.enabled {
            return Ok(Some(Caller::local()));
        }
        let hash = token_hash(bearer(authorization)?);
        let known = self.known.read().unwrap_or_else(|p| p.into_inner());
        Ok(known.get(&hash).map(|o| Caller {
            user: o.user.clone(),
            admin: o.admin,
        }))
    }

    /// The caller of a request with this `Authorization` header value (may
    /// query the store: call off the async threads).
    pub fn caller(&self, authorization: Option<&str>) -> Result<Caller, AuthError> {
        if let Some(c) = self.cached(authorization)? {
            return Ok(c);
        }
        let hash = token_hash(bearer(authorization)?);
        // Tokens created while the server runs are found here.
        let o = self
            .store
            .token_owner(&hash)
            .map_err(|e| AuthError::Store(e.to_string()))?
            .ok_or(AuthError::Unknown)?;
        self.known
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .insert(hash, o.clone());
        Ok(Caller {
            user: o.user,
            admin: o.admin,
        })
    }
}

/// The token of an `Authorization: Bearer TOKEN` header value.
fn bearer(authorization: Option<&str>) -> Result<&str, AuthError> {
    authorization
        .and_then(|h| {
            let (scheme, rest) = h.trim().split_once(' ')?;
            scheme.eq_ignore_ascii_case("bearer").then(|| rest.trim())
        })
        .filter(|t| !t.is_empty())
        .ok_or(AuthError::Missing)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_random_and_only_their_hash_is_stored() {
        let store = Arc::new(Store::in_memory().unwrap());
        let t1 = create_token(&store, "ada", false).unwrap();
        let t2 = create_token(&store, "ada", true).unwrap();
        assert_ne!(t1, t2);
        assert!(t1.starts_with("rct_") && t1.len() == 4 + 43, "{t1}");
        assert!(
            store.token_owner(&t1).unwrap().is_none(),
            "the token itself is not a key"
        );
        let auth = Auth::new(true, store.clone());
        let c = auth.caller(Some(&format!("Bearer {t1}"))).unwrap();
        assert_eq!((c.user.as_str(), c.admin), ("ada", false));
        let c = auth.caller(Some(&format!("bearer  {t2} "))).unwrap();
        assert!(c.admin);
        assert_eq!(auth.caller(None), Err(AuthError::Missing));
        assert_eq!(auth.caller(Some("Basic abc")), Err(AuthError::Missing));
        assert_eq!(auth.caller(Some("Bearer ")), Err(AuthError::Missing));
        assert_eq!(
            auth.caller(Some(&format!("Bearer {t1}x"))),
            Err(AuthError::Unknown)
        );
        assert!(create_token(&store, "bad name", false).is_err());
        assert!(create_token(&store, "", false).is_err());
        let off = Auth::new(false, store);
        assert_eq!(off.caller(None).unwrap(), Caller::local());
    }

    #[test]
    fn auth_defaults_to_on_beyond_loopback() {
        let lo: SocketAddr = "127.0.0.1:8080".parse().unwrap();
        let lo6: SocketAddr = "[::1]:8080".parse().unwrap();
        let any: SocketAddr = "0.0.0.0:8080".parse().unwrap();
        assert!(!auth_enabled(None, &lo) && !auth_enabled(None, &lo6));
        assert!(auth_enabled(None, &any));
        assert!(auth_enabled(Some(AuthMode::On), &lo));
        assert!(!auth_enabled(Some(AuthMode::Off), &any));
    }

    #[test]
    fn access_rules() {
        let ada = Caller {
            user: "ada".into(),
            admin: false,
        };
        assert!(ada.may_access(Some("ada")));
        assert!(!ada.may_access(Some("bob")));
        assert!(!ada.may_access(None), "a pre-accounts job belongs to local");
        assert!(Caller::local().may_access(Some("bob")));
    }

    #[test]
    fn hash_is_sha256_hex() {
        assert_eq!(
            token_hash("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
