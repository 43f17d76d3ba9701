"""Guidance: lines and swaths (lines), loaders (loaders), the control point
(control_point), path-tracking controllers (steering), the Guidance object
(guidance), operator control over a UNIX socket (control) and `canav line`
(cli). See docs/guidance.md."""
