/* usmf_ns.h: the model's namespace, so that the sources of several native FMUs link into one
 * program (what a tool importing source-code FMUs builds: Simulink, Dymola; docs/other-tools.md).
 *
 * Every external name of a model's sources is model-prefixed or static: the shared helpers are
 * declared under their short names (usmf_repr, usm_sig, ...) and each header maps them to
 * USMF_NS(name) = <USMF_ID>_<name>, e.g. BCITSMC_usmf_repr, the way fmi2Functions.h maps
 * fmi2DoStep to FMI2_FUNCTION_PREFIX ## fmi2DoStep. The model cores' own functions carry the model
 * name already (USMPlant_step, BCITSMC_step). USMF_ID comes from usmf_id.h: in an FMU's sources/
 * the generated one naming the model (usmforce.tools.native_sources.id_header); the one in
 * fmu_runtime/c/ names the helpers compiled on their own (outside any FMU, by the tests).
 *
 * The fmi2 functions follow the standard instead: unprefixed (the names a binary exports), or
 * <prefix>fmi2DoStep when the sources are compiled with -DFMI2_FUNCTION_PREFIX=<prefix>
 * (fmi2Functions.h). tests/native/test_linked_sources.py checks both with nm.
 */
#ifndef USMF_NS_H
#define USMF_NS_H

#include "usmf_id.h"

#define USMF_NS_PASTE(id, name) id##_##name
#define USMF_NS_EXPAND(id, name) USMF_NS_PASTE(id, name)
#define USMF_NS(name) USMF_NS_EXPAND(USMF_ID, name)

#endif
