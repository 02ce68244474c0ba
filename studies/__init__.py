"""The studies (granval.studies), above the engines: what the engines cost and how accurate they are, measured
on the paper's scenes in both: `bench` (particle-steps per second, what each effect costs), `accuracy` (error
against cost over N, k_n, integrator, friction), `verify` (Chung & Ooi's tests against the closed forms) and
`cost` (`granval plan`'s estimate from the bench's rates). They drive the engines and the protocol, never the
reports or the command line."""
