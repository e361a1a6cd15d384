//! Where the client finds its server and API token.
//!
//! In order: `--server` / `--token` (or `ROCKCUT_SERVER` / `ROCKCUT_TOKEN`),
//! then the config file `$ROCKCUT_CONFIG`, else
//! `$XDG_CONFIG_HOME/rockcut/config.toml` (default `~/.config/rockcut/config.toml`),
//! then `http://127.0.0.1:8080` and no token. The file holds `key = "value"`
//! lines (a small TOML subset): `server` and `token`; `#` starts a comment.
use std::path::PathBuf;

pub const DEFAULT_SERVER: &str = "http://127.0.0.1:8080";

#[derive(Debug, Default, PartialEq)]
pub struct FileConfig {
    pub server: Option<String>,
    pub token: Option<String>,
}

/// The config file to read, if any is named or exists at the default place.
pub fn path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ROCKCUT_CONFIG") {
        return Some(PathBuf::from(p));
    }
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("rockcut").join("config.toml"))
}

/// Parse the file's text; errors name the line.
pub fn parse(text: &str) -> Result<FileConfig, String> {
    let mut c = FileConfig::default();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (key, value) = line
            .split_once('=')
            .ok_or_else(|| format!("line {}: expected key = \"value\"", n + 1))?;
        let value = value.trim();
        let value = value
            .strip_prefix('"')
            .and_then(|v| v.strip_suffix('"'))
            .ok_or_else(|| format!("line {}: the value must be a \"quoted string\"", n + 1))?;
        match key.trim() {
            "server" => c.server = Some(value.to_string()),
            "token" => c.token = Some(value.to_string()),
            k => {
                return Err(format!(
                    "line {}: unknown key {k:?} (use server, token)",
                    n + 1
                ))
            }
        }
    }
    Ok(c)
}

/// The config file's settings; a missing default file is no error, a named one is.
pub fn load() -> Result<FileConfig, String> {
    let Some(p) = path() else {
        return Ok(FileConfig::default());
    };
    match std::fs::read_to_string(&p) {
        Ok(text) => parse(&text).map_err(|e| format!("{}: {e}", p.display())),
        Err(e)
            if e.kind() == std::io::ErrorKind::NotFound
                && std::env::var_os("ROCKCUT_CONFIG").is_none() =>
        {
            Ok(FileConfig::default())
        }
        Err(e) => Err(format!("{}: {e}", p.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_server_and_token() {
        let c = parse("# mine\nserver = \"http://lab:8080\"\n\ntoken = \"rct_abc\"  \n").unwrap();
        assert_eq!(
            c,
            FileConfig {
                server: Some("http://lab:8080".into()),
                token: Some("rct_abc".into())
            }
        );
        assert!(parse("token = rct_abc").unwrap_err().contains("line 1"));
        assert!(parse("\ncolor = \"red\"").unwrap_err().contains("line 2"));
        assert!(parse("just words").is_err());
    }
}
