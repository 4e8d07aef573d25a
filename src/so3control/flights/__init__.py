"""Built-in flight files (TOML): `so3control flights` lists them, `so3control show NAME` prints one."""
