// OSQP's build configuration of the osqp 1.1.3 wheel whose C library this core links
// (osqp/ext_builtin*.so): builtin algebra (QDLDL), double OSQPFloat, 32-bit OSQPInt, settings not
// packed. Checked against the wheel: osqp_set_default_settings() fills an int-sized layout
// (rho at byte 32, sigma at 48, alpha at 56) and osqp_capabilities() reports the direct solver,
// code generation, matrix updates and derivatives, no indirect solver.
#ifndef OSQP_CONFIGURE_H
#define OSQP_CONFIGURE_H

#define OSQP_ALGEBRA_BUILTIN
#define OSQP_ENABLE_PRINTING
#define OSQP_ENABLE_PROFILING
#define OSQP_ENABLE_INTERRUPT
#define OSQP_ENABLE_DERIVATIVES
/* OSQP_USE_LONG, OSQP_USE_FLOAT, OSQP_EMBEDDED_MODE and OSQP_PACK_SETTINGS stay undefined. */

#endif /* OSQP_CONFIGURE_H */
